#include "pipeline/distributed.h"

#include <spdlog/spdlog.h>
#include "core/torch_api.h"
#if MSHAPE_HAVE_GLOO
#include <torch/csrc/distributed/c10d/ProcessGroupGloo.hpp>
#include <torch/csrc/distributed/c10d/TCPStore.hpp>
#endif

#include <chrono>
#include <cstdlib>

#include "core/error.h"

namespace mshape::pipeline {

namespace {
struct HostPort {
  std::string host;
  uint16_t port = 0;
};

HostPort parse_master(const std::string& master) {
  const auto colon = master.rfind(':');
  MSHAPE_CHECK(colon != std::string::npos && colon > 0 && colon + 1 < master.size(),
               "--master must be HOST:PORT, got '", master, "'");
  const std::string port_text = master.substr(colon + 1);
  char* end = nullptr;
  const long port = std::strtol(port_text.c_str(), &end, 10);
  MSHAPE_CHECK(end && *end == '\0' && port > 0 && port < 65536,
               "--master: port must be 1..65535, got '", port_text, "'");
  return {master.substr(0, colon), static_cast<uint16_t>(port)};
}

[[maybe_unused]] bool is_loopback(const std::string& host) {
  return host == "localhost" || host.rfind("127.", 0) == 0 || host == "::1";
}
}  // namespace

void DistributedOptions::check() const {
  MSHAPE_CHECK(world_size >= 1, "--world-size must be >= 1, got ", world_size);
  MSHAPE_CHECK(rank >= 0 && rank < world_size, "--rank must be in 0..", world_size - 1, ", got ",
               rank);
  MSHAPE_CHECK(timeout_s >= 1, "distributed timeout must be >= 1 s, got ", timeout_s);
  if (enabled()) parse_master(master);
}

#if MSHAPE_HAVE_GLOO
bool distributed_available() { return true; }

struct ProcessGroup::Impl {
  c10::intrusive_ptr<c10d::Store> store;
  c10::intrusive_ptr<c10d::ProcessGroupGloo> group;
  int rank = 0, world = 1;

  // Gloo reduces host tensors; device tensors go through a host copy.
  template <typename Op>
  void run(at::Tensor& t, Op op, const char* what) {
    TORCH_CHECK(t.is_contiguous(), "ProcessGroup::", what, ": tensor must be contiguous");
    at::Tensor host = t.is_cuda() ? t.cpu() : t;
    std::vector<at::Tensor> v{host};
    try {
      op(v)->wait();
    } catch (const c10::Error& e) {
      fail("distributed ", what, " failed on rank ", rank,
           " (another rank died or timed out?): ", std::string(e.what_without_backtrace()));
    }
    if (t.is_cuda()) t.copy_(host);
  }
};

ProcessGroup::ProcessGroup(const DistributedOptions& options) : impl_(std::make_unique<Impl>()) {
  options.check();
  const HostPort hp = parse_master(options.master);
  impl_->rank = options.rank;
  impl_->world = options.world_size;
  const auto timeout = std::chrono::milliseconds(1000LL * options.timeout_s);
  c10d::TCPStoreOptions so;
  so.port = hp.port;
  so.isServer = options.rank == 0;
  so.numWorkers = static_cast<size_t>(options.world_size);
  so.waitWorkers = true;
  so.timeout = timeout;
  try {
    impl_->store = c10::make_intrusive<c10d::TCPStore>(hp.host, so);
    auto go = c10d::ProcessGroupGloo::Options::create(timeout);
    // Bind the transport to the interface that reaches the master: loopback
    // for single-machine runs, else this host's address (or an interface the
    // user names in MSHAPE_GLOO_IFNAME).
    if (const char* ifname = std::getenv("MSHAPE_GLOO_IFNAME")) {
      go->devices.push_back(c10d::ProcessGroupGloo::createDeviceForInterface(ifname));
    } else if (is_loopback(hp.host)) {
      go->devices.push_back(c10d::ProcessGroupGloo::createDeviceForHostname("127.0.0.1"));
    } else {
      go->devices.push_back(c10d::ProcessGroupGloo::createDefaultDevice());
    }
    go->threads = 1;
    impl_->group = c10::make_intrusive<c10d::ProcessGroupGloo>(impl_->store, options.rank,
                                                               options.world_size, go);
  } catch (const c10::Error& e) {
    fail("cannot join the process group at ", options.master, " as rank ", options.rank, " of ",
         options.world_size, ": ", std::string(e.what_without_backtrace()));
  } catch (const std::exception& e) {
    fail("cannot join the process group at ", options.master, " as rank ", options.rank, " of ",
         options.world_size, ": ", e.what());
  }
  spdlog::info("distributed: rank {} of {} joined at {} (gloo)", options.rank, options.world_size,
               options.master);
}

ProcessGroup::~ProcessGroup() = default;
int ProcessGroup::rank() const { return impl_->rank; }
int ProcessGroup::world_size() const { return impl_->world; }

void ProcessGroup::all_reduce_sum(at::Tensor& t) {
  impl_->run(
      t, [&](std::vector<at::Tensor>& v) { return impl_->group->allreduce(v); }, "all_reduce");
}

void ProcessGroup::all_reduce_max(at::Tensor& t) {
  c10d::AllreduceOptions o;
  o.reduceOp = c10d::ReduceOp::MAX;
  impl_->run(
      t, [&](std::vector<at::Tensor>& v) { return impl_->group->allreduce(v, o); }, "all_reduce");
}

void ProcessGroup::broadcast(at::Tensor& t, int root) {
  c10d::BroadcastOptions o;
  o.rootRank = root;
  impl_->run(
      t, [&](std::vector<at::Tensor>& v) { return impl_->group->broadcast(v, o); }, "broadcast");
}

#else   // !MSHAPE_HAVE_GLOO
bool distributed_available() { return false; }

struct ProcessGroup::Impl {
  int rank = 0, world = 1;
};

ProcessGroup::ProcessGroup(const DistributedOptions& options) : impl_(std::make_unique<Impl>()) {
  options.check();
  fail("--world-size ", options.world_size,
       ": this build has no multi-process training (its LibTorch comes without usable c10d Gloo "
       "headers, cmake/torch_features.cmake); train with one process, or micro_batches for the "
       "same trajectory");
}
ProcessGroup::~ProcessGroup() = default;
int ProcessGroup::rank() const { return impl_->rank; }
int ProcessGroup::world_size() const { return impl_->world; }
void ProcessGroup::all_reduce_sum(at::Tensor&) {}
void ProcessGroup::all_reduce_max(at::Tensor&) {}
void ProcessGroup::broadcast(at::Tensor&, int) {}
#endif  // MSHAPE_HAVE_GLOO

at::Tensor flatten_to_buffer(const std::vector<at::Tensor>& tensors) {
  std::vector<at::Tensor> flat;
  flat.reserve(tensors.size());
  for (const auto& t : tensors) flat.push_back(t.reshape({-1}).to(torch::kFloat32));
  return flat.empty() ? torch::zeros({0}) : torch::cat(flat);
}

void unflatten_from_buffer(const at::Tensor& buffer, std::vector<at::Tensor>& tensors) {
  int64_t offset = 0;
  for (auto& t : tensors) {
    const int64_t n = t.numel();
    TORCH_INTERNAL_ASSERT(offset + n <= buffer.numel());
    t.copy_(buffer.slice(0, offset, offset + n).view(t.sizes()));
    offset += n;
  }
  TORCH_INTERNAL_ASSERT(offset == buffer.numel());
}

}  // namespace mshape::pipeline
