// The TFJS graph executor: feeds checked against the placeholders, the nodes
// a fetch needs scheduled in topological order, activations released as soon
// as their last consumer has run. Loading is tfjs_loader.cpp, the op kernels
// tfjs_ops.cpp.
#include "proxy/tfjs_graph.h"

#include "core/torch_api.h"

#include <spdlog/spdlog.h>

#include <algorithm>
#include <cstdlib>

#include "core/error.h"
#include "core/timer.h"
#include "proxy/tfjs_internal.h"

namespace mshape::proxy {

using tfjs::Node;
using tfjs::Op;
using tfjs::Ref;

std::string TfjsGraph::Impl::where(const Node& n) const {
  return str_cat(path, ": node '", n.name, "'");
}

Ref TfjsGraph::Impl::parse_ref(const std::string& s, const std::string& ctx) const {
  std::string name = s;
  int out = 0;
  const auto colon = s.rfind(':');
  if (colon != std::string::npos && colon + 1 < s.size() &&
      std::all_of(s.begin() + colon + 1, s.end(), ::isdigit)) {
    name = s.substr(0, colon);
    out = std::stoi(s.substr(colon + 1));
  }
  const auto it = index.find(name);
  MSHAPE_CHECK(it != index.end(), ctx, ": input '", s, "' names no node");
  return {it->second, out};
}

std::vector<at::Tensor> TfjsGraph::Impl::eval_checked(const Node& n,
                                                      const std::vector<at::Tensor>& in) const {
  try {
    return tfjs::eval_node(n, in);
  } catch (const mshape::Error& e) {
    fail(where(n), " (", n.op_name, "): ", e.what());
  } catch (const c10::Error& e) {
    const std::string msg = e.what_without_backtrace();
    fail(where(n), " (", n.op_name, "): ", msg.substr(0, msg.find('\n')));
  }
}

std::vector<int> TfjsGraph::Impl::schedule(const std::vector<Ref>& targets) const {
  std::vector<char> need(nodes.size(), 0);
  std::vector<int> stack;
  for (const auto& r : targets) stack.push_back(r.node);
  while (!stack.empty()) {
    const int i = stack.back();
    stack.pop_back();
    if (need[i]) continue;
    need[i] = 1;
    if (nodes[i].is_const) continue;
    for (const auto& r : nodes[i].inputs) stack.push_back(r.node);
  }
  std::vector<int> order;
  for (size_t i = 0; i < nodes.size(); ++i)
    if (need[i]) order.push_back(int(i));
  return order;
}

const std::string& TfjsGraph::path() const { return impl_->path; }
const std::vector<TfjsTensorSpec>& TfjsGraph::inputs() const { return impl_->inputs; }
const std::vector<TfjsTensorSpec>& TfjsGraph::outputs() const { return impl_->outputs; }
int64_t TfjsGraph::num_parameters() const { return impl_->num_parameters; }

namespace {

// `fetches` as node outputs; none = the signature's outputs.
std::vector<Ref> fetch_targets(const TfjsGraph::Impl& m, const std::vector<std::string>& fetches) {
  std::vector<Ref> targets;
  if (fetches.empty()) {
    MSHAPE_CHECK(!m.outputs.empty(), m.path, ": no fetches given and the model has no signature");
    for (const auto& s : m.outputs) targets.push_back(m.parse_ref(s.name, m.path));
  } else {
    for (const auto& f : fetches) targets.push_back(m.parse_ref(f, str_cat(m.path, ": fetch")));
  }
  return targets;
}

// Checks each feed against its placeholder's dtype and shape and stores it,
// on the graph's device, as that node's value.
void place_feeds(const TfjsGraph::Impl& m, const std::map<std::string, at::Tensor>& feeds,
                 std::vector<std::vector<at::Tensor>>& values) {
  for (const auto& [name, t] : feeds) {
    const Ref r = m.parse_ref(name, str_cat(m.path, ": feed"));
    const Node& n = m.nodes[r.node];
    MSHAPE_CHECK(n.op == Op::kPlaceholder, m.path, ": feed '", name, "' is not a Placeholder");
    const auto want = tfjs::tf_dtype(n.placeholder_dtype, m.where(n));
    MSHAPE_CHECK(t.scalar_type() == want, m.path, ": feed '", name, "': expected ",
                 c10::toString(want), ", got ", c10::toString(t.scalar_type()));
    bool shape_ok = n.placeholder_shape.empty() || t.dim() == int64_t(n.placeholder_shape.size());
    for (size_t d = 0; shape_ok && d < n.placeholder_shape.size(); ++d)
      shape_ok = n.placeholder_shape[d] < 0 || n.placeholder_shape[d] == t.size(d);
    if (!shape_ok) {
      std::string want_s;
      for (int64_t d : n.placeholder_shape) want_s += str_cat(want_s.empty() ? "" : ",", d);
      fail(m.path, ": feed '", name, "': expected shape [", want_s, "], got ", t.sizes());
    }
    values[r.node] = {t.to(m.device)};
  }
}

// Runs the nodes of `order` (placeholders already in `values`), releasing
// each intermediate value after its last use; the targets keep theirs.
void execute(const TfjsGraph::Impl& m, const std::vector<int>& order,
             const std::vector<Ref>& targets, std::vector<std::vector<at::Tensor>>& values) {
  // Reference counts so intermediate activations are released early.
  std::vector<int> uses(m.nodes.size(), 0);
  for (int i : order)
    if (!m.nodes[i].is_const)
      for (const auto& r : m.nodes[i].inputs) ++uses[r.node];
  for (const auto& r : targets) ++uses[r.node];

  // MSHAPE_TFJS_PROFILE=1: time per op type, logged at info level.
  static const bool profile = [] {
    const char* e = std::getenv("MSHAPE_TFJS_PROFILE");
    return e && *e && *e != '0';
  }();
  std::map<std::string, double> op_ms;
  std::vector<at::Tensor> in;
  for (int i : order) {
    const Node& n = m.nodes[i];
    if (n.is_const) {
      values[i] = n.values;
      continue;
    }
    if (n.op == Op::kPlaceholder) {
      MSHAPE_CHECK(!values[i].empty(), m.path, ": no feed for placeholder '", n.name, "'");
      continue;
    }
    in.clear();
    for (const auto& r : n.inputs) {
      MSHAPE_CHECK(size_t(r.output) < values[r.node].size(), m.where(n),
                   ": input refers to output ", r.output, " of '", m.nodes[r.node].name,
                   "', which has ", values[r.node].size());
      in.push_back(values[r.node][r.output]);
    }
    for (const auto& r : n.inputs)
      if (--uses[r.node] == 0) values[r.node].clear();
    if (profile) {
      const Timer t;
      values[i] = m.eval_checked(n, in);
      op_ms[n.op_name] += t.ms();
    } else {
      values[i] = m.eval_checked(n, in);
    }
  }
  if (profile)
    for (const auto& [op, ms] : op_ms) spdlog::info("{}: {} {:.2f} ms", m.path, op, ms);
}

}  // namespace

std::vector<at::Tensor> TfjsGraph::run(const std::map<std::string, at::Tensor>& feeds,
                                       const std::vector<std::string>& fetches) const {
  torch::InferenceMode guard;
  const Impl& m = *impl_;
  const std::vector<Ref> targets = fetch_targets(m, fetches);
  std::vector<std::vector<at::Tensor>> values(m.nodes.size());
  place_feeds(m, feeds, values);
  execute(m, m.schedule(targets), targets, values);
  std::vector<at::Tensor> out;
  for (const auto& r : targets) {
    MSHAPE_CHECK(size_t(r.output) < values[r.node].size(), m.path, ": fetch '",
                 m.nodes[r.node].name, ":", r.output, "' does not exist");
    out.push_back(values[r.node][r.output]);
  }
  return out;
}

}  // namespace mshape::proxy
