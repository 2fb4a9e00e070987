#pragma once
// Multi-process data parallelism on the c10d process groups that LibTorch
// ships. Every rank runs the same training loop on its own synthetic stream;
// once per step the ranks sum one flat buffer (gradients, BatchNorm running
// statistics, loss terms, stop/NaN flags) so that every rank applies the same
// update and stays bit-identical to the others.
//
// Backend: Gloo over TCP (rank 0 hosts the rendezvous store at `master`).
// Tensors on a CUDA device are staged through host memory, so the same code
// runs on CPU and GPU builds; NCCL is not used (see docs/training.md).

#include <ATen/core/Tensor.h>

#include <memory>
#include <string>
#include <vector>

namespace mshape::pipeline {

// Whether this build has c10d's Gloo backend (cmake/torch_features.cmake:
// Debian's LibTorch yes; PyTorch's pip LibTorch ships no gloo headers). Without
// it ProcessGroup's constructor throws and only single-process training runs.
bool distributed_available();

// Set per process on the command line (the rank differs), so not part of the
// YAML config.
struct DistributedOptions {
  int world_size = 1;                      // number of processes
  int rank = 0;                            // this process, 0 .. world_size-1
  std::string master = "127.0.0.1:29500";  // HOST:PORT of rank 0's rendezvous store
  int timeout_s = 300;                     // a rank silent for this long is an error, not a hang
  bool enabled() const { return world_size > 1; }
  void check() const;
};

class ProcessGroup {
 public:
  // Connects to the other ranks (blocks until all have joined or timeout_s
  // passes; throws mshape::Error naming `master` then).
  explicit ProcessGroup(const DistributedOptions& options);
  ~ProcessGroup();
  ProcessGroup(const ProcessGroup&) = delete;
  ProcessGroup& operator=(const ProcessGroup&) = delete;

  int rank() const;
  int world_size() const;

  // In place, across ranks. `t`: contiguous float32/float64 tensor, any device.
  void all_reduce_sum(at::Tensor& t);
  void all_reduce_max(at::Tensor& t);
  void broadcast(at::Tensor& t, int root = 0);

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

// Concatenates `tensors` (defined, any float dtype, one device) into one 1-D
// float32 buffer on that device, and copies such a buffer back into them.
at::Tensor flatten_to_buffer(const std::vector<at::Tensor>& tensors);
void unflatten_from_buffer(const at::Tensor& buffer, std::vector<at::Tensor>& tensors);

}  // namespace mshape::pipeline
