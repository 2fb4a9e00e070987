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
  CHECK_THROWS_WITH(load(bad), bad + ": key 'base': expected a file name or a list of file names");
  // Diamond (two bases sharing one) is not a cycle.
  d.write("shared.yaml", "top: 5\n");
  d.write("l.yaml", "base: shared.yaml\n");
  d.write("r.yaml", "base: shared.yaml\n");
  CHECK(load(d.write("diamond.yaml", "base: [l.yaml, r.yaml]\n")).top == 5);
}

TEST_CASE("config: unknown keys are rejected with full path, file and suggestion") {
  TempDir d;
  std::string p = d.write("cpu.yaml", "train:\n  optim:\n    lrr: 0.1\n");
  CHECK_THROWS_WITH(load(p), p + ": unknown key 'train.optim.lrr' (did you mean 'lr'?)");
  std::string q = d.write("q.yaml", "trian: {}\n");
  CHECK_THROWS_WITH(load(q), q + ": unknown key 'trian' (did you mean 'train'?)");
  std::string z = d.write("z.yaml", "train: {zzzzzz: 1}\n");
  CHECK_THROWS_WITH(load(z), z + ": unknown key 'train.zzzzzz'");
  // The file named is the one the key came from.
  d.write("base.yaml", "train: {batchsize: 3}\n");
  std::string c = d.write("child.yaml", "base: base.yaml\ntop: 2\n");
  CHECK_THROWS_WITH(load(c), (d.path / "base.yaml").string() +
                                 ": unknown key 'train.batchsize' (did you mean 'batch_size'?)");
  // A scalar where a group is expected.
  std::string g = d.write("g.yaml", "train: 5\n");
  CHECK_THROWS_WITH(load(g), g + ": key 'train': expected a group of options (a map), got '5'");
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
        "key 'train.batch_size': expected an integer, got 'abc'");
  CHECK(err("train: {batch_size: 1.5}") ==
        "key 'train.batch_size': expected an integer, got '1.5'");
  CHECK(err("train: {batch_size: 3000000000}") ==
        "key 'train.batch_size': expected an integer in [-2147483648, 2147483647], got "
        "'3000000000'");
  CHECK(err("train: {batch_size: [1]}") ==
        "key 'train.batch_size': expected an integer, got a list");
  CHECK(err("train: {batch_size: }") == "key 'train.batch_size': expected an integer, got null");
  CHECK(err("train: {data_seed: -1}") ==
        "key 'train.data_seed': expected a non-negative integer, got '-1'");
  CHECK(err("train: {shuffle: maybe}") ==
        "key 'train.shuffle': expected true or false, got 'maybe'");
  CHECK(err("train: {name: {a: 1}}") == "key 'train.name': expected a string, got a map");
  CHECK(err("train: {optim: {lr: fast}}") == "key 'train.optim.lr': expected a number, got 'fast'");
  CHECK(err("train: {optim: {lr: 0x10}}") == "key 'train.optim.lr': expected a number, got '0x10'");
  CHECK(err("train: {optim: {momentum: 1e40}}") ==
        "key 'train.optim.momentum': expected a number (float), got '1e40'");
  CHECK(err("train: {milestones: 3}") == "key 'train.milestones': expected a list, got '3'");
  CHECK(err("train: {milestones: [1, x]}") ==
        "key 'train.milestones[1]': expected an integer, got 'x'");
  CHECK(err("train: {optim: {betas: [0.1, [2]]}}") ==
        "key 'train.optim.betas[1]': expected a number, got a list");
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
                    "--set: unknown key 'train.optim.lrr' (did you mean 'lr'?)");
  CHECK_THROWS_WITH(load(p, {"train.batch_size=abc"}),
                    "--set: key 'train.batch_size': expected an integer, got 'abc'");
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
                    (d.path / "a.yaml").string() + ": key 'train.optim': lr must be > 0, got -1");
  CHECK_THROWS_WITH(load(d.write("b.yaml", "train: {batch_size: 0}\n")),
                    (d.path / "b.yaml").string() + ": key 'train': batch_size must be > 0, got 0");
  CHECK_THROWS_WITH(
      load(d.write("c.yaml", "runtime: {threads: -2}\n")),
      Catch::StartsWith((d.path / "c.yaml").string() + ": key 'runtime': threads must be >= 0"));
  CHECK_THROWS_WITH(load(d.write("e.yaml", "top: 13\n")),
                    (d.path / "e.yaml").string() + ": top must not be 13");
  // Unknown keys are reported before checks (a typo leaves the default in place).
  CHECK_THROWS_WITH(load(d.write("f.yaml", "train: {batch_size: 0, bach: 1}\n")),
                    Catch::Contains("unknown key 'train.bach'"));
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
  CHECK_THROWS_WITH(bad.bind(r2), "inline: unknown key 'nope'");
}
