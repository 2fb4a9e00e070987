#include <catch2/catch.hpp>

#include <cmath>
#include <filesystem>
#include <limits>
#include <string>
#include <vector>

#include <unistd.h>

#include "common/test_support.h"
#include "core/error.h"
#include "core/fs.h"
#include "core/options.h"
#include "core/runtime.h"
#include "io/config.h"

namespace fs = std::filesystem;

namespace {

struct OptimOptions {
  double lr = 1e-3;
  float momentum = 0.9f;
  std::vector<double> betas{0.9, 0.999};
  void visit(mshape::OptionsVisitor& v) {
    v.field("lr", lr);
    v.field("momentum", momentum);
    v.field("betas", betas);
  }
  void check() const { MSHAPE_CHECK(lr > 0, "lr must be > 0, got ", lr); }
};

struct TrainOptions {
  int batch_size = 8;
  int64_t steps = 1000;
  uint64_t data_seed = 7;
  bool shuffle = true;
  std::string name = "run";
  std::vector<int> milestones{100, 200};
  std::vector<std::string> datasets{"a"};
  OptimOptions optim;
  void visit(mshape::OptionsVisitor& v) {
    v.field("batch_size", batch_size);
    v.field("steps", steps);
    v.field("data_seed", data_seed);
    v.field("shuffle", shuffle);
    v.field("name", name);
    v.field("milestones", milestones);
    v.field("datasets", datasets);
    v.field("optim", optim);
  }
  void check() const { MSHAPE_CHECK(batch_size > 0, "batch_size must be > 0, got ", batch_size); }
};

struct Root {
  mshape::RuntimeOptions runtime;
  TrainOptions train;
  int top = 1;
  void visit(mshape::OptionsVisitor& v) {
    v.field("runtime", runtime);
    v.field("train", train);
    v.field("top", top);
  }
  void check() const { MSHAPE_CHECK(top != 13, "top must not be 13"); }
};

// Enum options (core/options.h), in structs of their own so that Root's
// pinned hash stays as it is.
enum class Rot { kAxisAngle, k6d };
MSHAPE_ENUM_NAMES(Rot, {Rot::kAxisAngle, "axis_angle"}, {Rot::k6d, "6d"})

struct HeadOpts {
  Rot rotation = Rot::kAxisAngle;
  double scale = 1.0;
  std::vector<double> weights;
  void visit(mshape::OptionsVisitor& v) {
    v.field("rotation", rotation);
    v.field("scale", scale);
    v.field("weights", weights);
  }
  void check() const {
    MSHAPE_CHECK(scale > 0, "scale must be > 0, got ", scale);
    MSHAPE_CHECK(rotation != Rot::k6d || weights.empty(), "6d takes no weights");
  }
};

struct Empty {
  void visit(mshape::OptionsVisitor&) {}
  void check() const {}
};

struct ModelOpts {
  HeadOpts head;
  Empty extra;
  void visit(mshape::OptionsVisitor& v) {
    v.field("head", head);
    v.field("extra", extra);
  }
  void check() const {}
};

struct EnumRoot {
  ModelOpts model;
  void visit(mshape::OptionsVisitor& v) { v.field("model", model); }
  void check() const {}
};

struct TempDir : mshape::test::TempDir {
  // Writes `text` to `name` inside the folder (subfolders made); its path.
  std::string write(const std::string& name, const std::string& text) const {
    std::string p = sub(name);
    mshape::write_file_atomic(p, text);
    return p;
  }
};

Root load(const std::string& path, const std::vector<std::string>& sets = {}) {
  Root r;
  mshape::io::load_config(r, path, sets);
  return r;
}

}  // namespace

TEST_CASE("config: values are bound, defaults kept") {
  TempDir d;
  std::string p = d.write("c.yaml", R"(
train:
  batch_size: 32
  shuffle: false
  name: exp1
  milestones: [5, 6, 7]
  datasets: [x, "y z"]
  data_seed: 18446744073709551615
  optim:
    lr: 2.5e-4
    betas: [0.5, 1]
runtime:
  threads: 2
  device: cpu
)");
  Root r = load(p);
  CHECK(r.train.batch_size == 32);
  CHECK(r.train.steps == 1000);  // default
  CHECK_FALSE(r.train.shuffle);
  CHECK(r.train.name == "exp1");
  CHECK(r.train.milestones == std::vector<int>{5, 6, 7});
  CHECK(r.train.datasets == std::vector<std::string>{"x", "y z"});
  CHECK(r.train.data_seed == std::numeric_limits<uint64_t>::max());
  CHECK(r.train.optim.lr == 2.5e-4);
  CHECK(r.train.optim.momentum == 0.9f);
  CHECK(r.train.optim.betas == std::vector<double>{0.5, 1.0});
  CHECK(r.runtime.threads == 2);
  CHECK(r.runtime.device == "cpu");
  CHECK(r.top == 1);
}

TEST_CASE("config: empty file and no file give defaults") {
  TempDir d;
  Root r = load(d.write("empty.yaml", "# nothing\n"));
  CHECK(r.train.batch_size == 8);
  Root r2 = load("", {"top=3"});
  CHECK(r2.top == 3);
  Root r3 = load(d.write("null_group.yaml", "train:\n"));
  CHECK(r3.train.batch_size == 8);
}

TEST_CASE("config: base files merge deeply, child wins, lists replaced") {
  TempDir d;
  d.write("configs/common/base.yaml", R"(
train:
  batch_size: 16
  steps: 50
  milestones: [1, 2, 3]
  optim: {lr: 0.1, momentum: 0.5}
top: 2
)");
  d.write("configs/common/extra.yaml", R"(
base: base.yaml
train:
  steps: 60
  optim: {momentum: 0.25}
)");
  d.write("configs/other.yaml", "top: 4\ntrain: {name: other}\n");
  std::string child = d.write("configs/child.yaml", R"(
base: [common/extra.yaml, other.yaml]
train:
  batch_size: 4
  milestones: [9]
  optim:
    lr: 0.01
)");
  Root r = load(child);
  CHECK(r.train.batch_size == 4);                    // child
  CHECK(r.train.steps == 60);                        // extra over base
  CHECK(r.train.milestones == std::vector<int>{9});  // list replaced whole
  CHECK(r.train.optim.lr == 0.01);                   // deep: child
  CHECK(r.train.optim.momentum == 0.25f);            // deep: extra
  CHECK(r.train.name == "other");                    // second base
  CHECK(r.top == 4);                                 // later base wins over earlier
}

TEST_CASE("config: base cycles and missing bases are reported") {
  TempDir d;
  std::string a = d.write("a.yaml", "base: b.yaml\ntop: 1\n");
  d.write("b.yaml", "base: sub/../a.yaml\n");
  CHECK_THROWS_WITH(load(a), Catch::Contains("base cycle") && Catch::Contains("a.yaml -> ") &&
                                 Catch::Contains("b.yaml -> "));
  std::string self = d.write("self.yaml", "base: self.yaml\n");
  CHECK_THROWS_WITH(load(self), Catch::Contains("base cycle"));
  std::string m = d.write("m.yaml", "base: missing.yaml\n");
  CHECK_THROWS_WITH(
      load(m), Catch::StartsWith(m + ": base: ") && Catch::Contains("missing.yaml: cannot open"));
  std::string bad = d.write("bad.yaml", "base: {x: 1}\n");
  CHECK_THROWS_WITH(load(bad), bad + ": base: expected a file name or a list of file names");
  // Diamond (two bases sharing one) is not a cycle.
  d.write("shared.yaml", "top: 5\n");
  d.write("l.yaml", "base: shared.yaml\n");
  d.write("r.yaml", "base: shared.yaml\n");
  CHECK(load(d.write("diamond.yaml", "base: [l.yaml, r.yaml]\n")).top == 5);
}

TEST_CASE("config: unknown keys are rejected with full path, file and suggestion") {
  TempDir d;
  std::string p = d.write("cpu.yaml", "train:\n  optim:\n    lrr: 0.1\n");
  CHECK_THROWS_WITH(load(p), p + ": train.optim.lrr: unknown key (did you mean 'lr'?)");
  std::string q = d.write("q.yaml", "trian: {}\n");
  CHECK_THROWS_WITH(load(q), q + ": trian: unknown key (did you mean 'train'?)");
  std::string z = d.write("z.yaml", "train: {zzzzzz: 1}\n");
  CHECK_THROWS_WITH(load(z), z + ": train.zzzzzz: unknown key");
  // The file named is the one the key came from.
  d.write("base.yaml", "train: {batchsize: 3}\n");
  std::string c = d.write("child.yaml", "base: base.yaml\ntop: 2\n");
  CHECK_THROWS_WITH(load(c), (d.path / "base.yaml").string() +
                                 ": train.batchsize: unknown key (did you mean 'batch_size'?)");
  // A scalar where a group is expected.
  std::string g = d.write("g.yaml", "train: 5\n");
  CHECK_THROWS_WITH(load(g), g + ": train: expected a group of options (a map), got '5'");
}

TEST_CASE("config: wrong types are named") {
  TempDir d;
  auto err = [&](const std::string& yaml) {
    std::string p = d.write("t.yaml", yaml);
    try {
      load(p);
    } catch (const mshape::Error& e) {
      std::string m = e.what();
      REQUIRE(m.rfind(p + ":", 0) == 0);
      return m.substr(p.size() + (m.rfind(p + ": ", 0) == 0 ? 2 : 1));
    }
    return std::string("no error");
  };
  CHECK(err("train: {batch_size: abc}") ==
        "train.batch_size: expected an integer, got 'abc'");
  CHECK(err("train: {batch_size: 1.5}") ==
        "train.batch_size: expected an integer, got '1.5'");
  CHECK(err("train: {batch_size: 3000000000}") ==
        "train.batch_size: expected an integer in [-2147483648, 2147483647], got "
        "'3000000000'");
  CHECK(err("train: {batch_size: [1]}") ==
        "train.batch_size: expected an integer, got a list");
  CHECK(err("train: {batch_size: }") == "train.batch_size: expected an integer, got null");
  CHECK(err("train: {data_seed: -1}") ==
        "train.data_seed: expected a non-negative integer, got '-1'");
  CHECK(err("train: {shuffle: maybe}") ==
        "train.shuffle: expected true or false, got 'maybe'");
  CHECK(err("train: {name: {a: 1}}") == "train.name: expected a string, got a map");
  CHECK(err("train: {optim: {lr: fast}}") == "train.optim.lr: expected a number, got 'fast'");
  CHECK(err("train: {optim: {lr: 0x10}}") == "train.optim.lr: expected a number, got '0x10'");
  CHECK(err("train: {optim: {momentum: 1e40}}") ==
        "train.optim.momentum: expected a number (float), got '1e40'");
  CHECK(err("train: {milestones: 3}") == "train.milestones: expected a list, got '3'");
  CHECK(err("train: {milestones: [1, x]}") ==
        "train.milestones[1]: expected an integer, got 'x'");
  CHECK(err("train: {optim: {betas: [0.1, [2]]}}") ==
        "train.optim.betas[1]: expected a number, got a list");
  CHECK(err("[1, 2]") == "expected a map of options at the top level");
  CHECK(err("train: {a: 1, a: 2}") == "duplicate key 'train.a'");
  CHECK(err("train: [unclosed").rfind("1:", 0) == 0);  // "<file>:1:<col>: invalid YAML: ..."
}

TEST_CASE("config: special floats, booleans and quoted strings") {
  TempDir d;
  Root r = load(d.write("s.yaml", R"(
train:
  shuffle: off
  name: "123"
  optim: {lr: .inf, betas: [-.inf, .nan, 1e-3, -2]}
)"));
  CHECK_FALSE(r.train.shuffle);
  CHECK(r.train.name == "123");
  CHECK(std::isinf(r.train.optim.lr));
  CHECK(r.train.optim.betas[0] == -INFINITY);
  CHECK(std::isnan(r.train.optim.betas[1]));
  CHECK(r.train.optim.betas[3] == -2.0);
}

TEST_CASE("config: --set overrides") {
  TempDir d;
  std::string p = d.write("c.yaml", "train: {batch_size: 4, optim: {lr: 0.5}}\n");
  Root r = load(p, {"train.batch_size=64", "train.milestones=[1, 2]", "train.name=hello world",
                    "train.optim.lr=1e-5", "runtime.device=cpu", "train.datasets=[]",
                    "train.optim={momentum: 0.125}", "top=7"});
  CHECK(r.train.batch_size == 64);
  CHECK(r.train.milestones == std::vector<int>{1, 2});
  CHECK(r.train.name == "hello world");
  CHECK(r.train.optim.lr == 1e-5);
  CHECK(r.train.optim.momentum == 0.125f);  // map value merges into the group
  CHECK(r.train.datasets.empty());
  CHECK(r.runtime.device == "cpu");
  CHECK(r.top == 7);
  CHECK(load(p, {"train.name="}).train.name.empty());
  CHECK(load(p, {"train.name=a=b"}).train.name == "a=b");  // split at the first '='

  CHECK_THROWS_WITH(load(p, {"train.optim.lrr=1"}),
                    "--set train.optim.lrr: unknown key (did you mean 'lr'?)");
  CHECK_THROWS_WITH(load(p, {"train.batch_size=abc"}),
                    "--set train.batch_size: expected an integer, got 'abc'");
  CHECK_THROWS_WITH(load(p, {"train.batch_size"}), "--set 'train.batch_size': expected key=value");
  CHECK_THROWS_WITH(load(p, {"=3"}), "--set '=3': expected key=value");
  CHECK_THROWS_WITH(load(p, {"train..x=3"}), "--set 'train..x=3': empty key component");
  CHECK_THROWS_WITH(load(p, {"train.batch_size.x=3"}),
                    "--set 'train.batch_size.x=3': key 'train.batch_size' is '4', not a group "
                    "of options");
  CHECK_THROWS_WITH(load(p, {"train.milestones=[1"}),
                    Catch::StartsWith("--set 'train.milestones=[1': invalid YAML value"));
}

TEST_CASE("config: check() runs after binding with the key path") {
  TempDir d;
  CHECK_THROWS_WITH(load(d.write("a.yaml", "train: {optim: {lr: -1}}\n")),
                    (d.path / "a.yaml").string() + ": train.optim.lr must be > 0, got -1");
  CHECK_THROWS_WITH(load(d.write("b.yaml", "train: {batch_size: 0}\n")),
                    (d.path / "b.yaml").string() + ": train.batch_size must be > 0, got 0");
  CHECK_THROWS_WITH(
      load(d.write("c.yaml", "runtime: {threads: -2}\n")),
      Catch::StartsWith((d.path / "c.yaml").string() + ": runtime.threads must be >= 0"));
  CHECK_THROWS_WITH(load(d.write("e.yaml", "top: 13\n")),
                    (d.path / "e.yaml").string() + ": top must not be 13");
  // Unknown keys are reported before checks (a typo leaves the default in place).
  CHECK_THROWS_WITH(load(d.write("f.yaml", "train: {batch_size: 0, bach: 1}\n")),
                    Catch::Contains("train.bach: unknown key"));
}

TEST_CASE("config: resolved YAML lists every field and round-trips") {
  TempDir d;
  std::string p = d.write("c.yaml", R"(
train:
  name: "quote \" and \\ and\nnewline"
  optim: {lr: 0.1, momentum: 0.3, betas: [1e-300, .inf]}
  datasets: []
)");
  Root r = load(p);
  std::string yaml = mshape::io::resolved_yaml(r);
  CHECK(yaml.find("runtime:\n  threads: 0\n  blas_threads: 1\n  device: \"auto\"\n") == 0);
  CHECK(yaml.find("  batch_size: 8\n") != std::string::npos);
  CHECK(yaml.find("    lr: 0.1\n") != std::string::npos);
  CHECK(yaml.find("    momentum: 0.3\n") != std::string::npos);  // shortest float form
  CHECK(yaml.find("    betas: [1e-300, .inf]\n") != std::string::npos);
  CHECK(yaml.find("  datasets: []\n") != std::string::npos);
  CHECK(yaml.find("  milestones: [100, 200]\n") != std::string::npos);
  CHECK(yaml.find("top: 1\n") != std::string::npos);

  std::string out = (d.path / "out" / "run1").string();
  std::string written = mshape::io::write_resolved_config(out, r);
  CHECK(written == out + "/config.yaml");
  std::string text = mshape::read_text_file(written);
  CHECK(text.find("# hash: " + mshape::io::config_hash(r)) != std::string::npos);
  int files = 0;
  for (const auto& e : fs::directory_iterator(out)) {
    (void)e;
    ++files;
  }
  CHECK(files == 1);  // atomic write leaves no temp file

  Root back = load(written);
  CHECK(mshape::io::resolved_yaml(back) == yaml);
  CHECK(back.train.name == r.train.name);
  CHECK(back.train.optim.momentum == r.train.optim.momentum);
  CHECK(mshape::io::config_hash(back) == mshape::io::config_hash(r));
}

TEST_CASE("config: hash is stable and sensitive") {
  Root a, b;
  std::string h = mshape::io::config_hash(a);
  CHECK(h.size() == 16);
  CHECK(h == mshape::io::config_hash(b));
  // Pinned: the hash of the defaults must not change between runs or machines
  // unless a field changes (update when Root or RuntimeOptions change).
  CHECK(h == "7e9fccd9888ffe3d");
  b.train.optim.lr = 1.0000000000000002e-3;
  CHECK(mshape::io::config_hash(b) != h);
  Root c;
  c.train.name = "run ";
  CHECK(mshape::io::config_hash(c) != h);
  CHECK(mshape::io::config_hash_of_yaml("") == "cbf29ce484222325");
}

TEST_CASE("config: merged tree and Config::parse") {
  mshape::io::Config c = mshape::io::Config::parse("train: {batch_size: 2}\n", "inline");
  c.set("train.optim.lr=0.25");
  CHECK(c.merged_yaml() == "train:\n  batch_size: 2\n  optim:\n    lr: 0.25\n");
  Root r;
  c.bind(r);
  CHECK(r.train.batch_size == 2);
  CHECK(r.train.optim.lr == 0.25);
  mshape::io::Config bad = mshape::io::Config::parse("nope: 1\n", "inline");
  Root r2;
  CHECK_THROWS_WITH(bad.bind(r2), "inline: nope: unknown key");
}

TEST_CASE("config: enum options read and write their names") {
  TempDir d;
  EnumRoot r;
  mshape::io::load_config(r, d.write("e.yaml", "model: {head: {rotation: 6d}}\n"));
  CHECK(r.model.head.rotation == Rot::k6d);
  CHECK(mshape::enum_name(r.model.head.rotation) == std::string("6d"));
  const std::string yaml = mshape::io::resolved_yaml(r);
  CHECK(yaml ==
        "model:\n  head:\n    rotation: \"6d\"\n    scale: 1.0\n    weights: []\n  extra: {}\n");
  // The written file lists the allowed names as a comment and reads back.
  const std::string written = mshape::io::write_resolved_config(d.sub("out"), r);
  const std::string text = mshape::read_text_file(written);
  CHECK(text.find("    rotation: \"6d\"  # one of: axis_angle, 6d\n") != std::string::npos);
  CHECK(text.find("# hash: " + mshape::io::config_hash(r)) != std::string::npos);
  EnumRoot back;
  back.model.head.rotation = Rot::kAxisAngle;
  mshape::io::load_config(back, written);
  CHECK(back.model.head.rotation == Rot::k6d);
  CHECK(mshape::io::resolved_yaml(back) == yaml);
  // --set takes the name too; the default stays otherwise.
  EnumRoot s;
  mshape::io::load_config(s, "", {"model.head.rotation=axis_angle"});
  CHECK(s.model.head.rotation == Rot::kAxisAngle);
  CHECK(mshape::parse_enum<Rot>("6d", "x") == Rot::k6d);
  CHECK_THROWS_WITH(mshape::parse_enum<Rot>("6D", "x"),
                    "x: expected one of axis_angle, 6d; got '6D'");
}

TEST_CASE("config: a bad enum name is refused, listing the names") {
  TempDir d;
  EnumRoot r;
  const std::string p = d.write("bad.yaml", "model:\n  head:\n    rotation: foo\n");
  CHECK_THROWS_WITH(mshape::io::load_config(r, p),
                    p + ": model.head.rotation: expected one of axis_angle, 6d; got 'foo'");
  CHECK_THROWS_WITH(mshape::io::load_config(r, "", {"model.head.rotation=foo"}),
                    "--set model.head.rotation: expected one of axis_angle, 6d; got 'foo'");
  CHECK_THROWS_WITH(mshape::io::load_config(r, "", {"model.head.rotation=[6d]"}),
                    "--set model.head.rotation: expected one of axis_angle, 6d; got a list");
  // Names are case-sensitive, as everywhere in configs.
  CHECK_THROWS_WITH(mshape::io::load_config(r, "", {"model.head.rotation=AXIS_ANGLE"}),
                    Catch::Contains("expected one of axis_angle, 6d"));
}

TEST_CASE("config: a nested check() names the full key path once, and where the value came from") {
  TempDir d;
  auto load_enum = [](const std::string& path, const std::vector<std::string>& sets = {}) {
    EnumRoot r;  // fresh: a failed load leaves the values it bound
    mshape::io::load_config(r, path, sets);
  };
  const std::string p = d.write("c.yaml", "model: {head: {scale: -1}}\n");
  CHECK_THROWS_WITH(load_enum(p), p + ": model.head.scale must be > 0, got -1");
  // The value from --set: the message names --set, not the file.
  const std::string q = d.write("q.yaml", "model: {head: {rotation: 6d}}\n");
  CHECK_THROWS_WITH(load_enum(q, {"model.head.scale=-2"}),
                    "--set model.head.scale must be > 0, got -2");
  // A message that names no field gets the struct's path.
  CHECK_THROWS_WITH(load_enum(q, {"model.head.weights=[1]"}), q + ": model.head: 6d takes no weights");
  // A field that kept its default is blamed on the config loaded.
  const std::string e = d.write("e.yaml", "model: {head: {weights: [2]}}\n");
  CHECK_THROWS_WITH(load_enum(e, {"model.head.rotation=6d"}),
                    e + ": model.head: 6d takes no weights");
  // Three levels deep (Root: train.optim), from --set.
  CHECK_THROWS_WITH(load("", {"train.optim.lr=-1"}), "--set train.optim.lr must be > 0, got -1");
  // A bad --set type error names --set and the key.
  CHECK_THROWS_WITH(load("", {"train.optim.lr=x"}),
                    "--set train.optim.lr: expected a number, got 'x'");
}

TEST_CASE("config: the emitter writes groups without fields as {} and strings quoted") {
  EnumRoot r;
  r.model.head.weights = {0.5, -.0, 1e300};
  const std::string yaml = mshape::io::resolved_yaml(r);
  CHECK(yaml.find("    weights: [0.5, -0.0, 1e+300]\n  extra: {}\n") != std::string::npos);
  Root root;
  root.train.name = "tab\there: \"q\" #not a comment";
  root.train.datasets = {"", "a b", "yes"};
  const std::string y = mshape::io::resolved_yaml(root);
  CHECK(y.find("  name: \"tab\\there: \\\"q\\\" #not a comment\"\n") != std::string::npos);
  CHECK(y.find("  datasets: [\"\", \"a b\", \"yes\"]\n") != std::string::npos);
  Root back;
  mshape::io::Config::parse(y, "y").bind(back);
  CHECK(back.train.name == root.train.name);
  CHECK(back.train.datasets == root.train.datasets);
}
