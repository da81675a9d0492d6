#pragma once
// Private pickle virtual machine for the subset of opcodes PyTorch's torch.save emits (protocol 2,
// plus the protocol 3-5 opcodes that other writers use for the same objects). Like Python's
// Unpickler, classes, persistent ids, calls and BUILD go through hooks, so the torch-specific
// knowledge (which globals exist, how storages load, how tensors rebuild) lives in the caller.
//
// Values are mutable while unpickling (SETITEMS fills a dict already memoised and referenced), so
// they are a private node type; the torch reader converts the finished tree to io::PyObject.
#include <cstdint>
#include <functional>
#include <memory>
#include <span>
#include <string>
#include <string_view>
#include <utility>
#include <vector>

#include "robustcap/io/torch_checkpoint.h"

namespace robustcap::io::detail {

struct PickleNode;
using PickleRef = std::shared_ptr<PickleNode>;

struct PickleNode {
  enum class Kind : std::uint8_t { kNone, kBool, kInt, kFloat, kString, kBytes, kList, kTuple, kDict, kGlobal, kTensor, kStorage };
  Kind kind = Kind::kNone;
  bool flag = false;
  std::int64_t integer = 0;
  double real = 0.0;
  std::string text;                                    // kString / kBytes; kGlobal: "module.name"
  std::vector<PickleRef> items;                        // kList / kTuple
  std::vector<std::pair<PickleRef, PickleRef>> pairs;  // kDict (insertion order)
  TorchTensor tensor;                                  // kTensor
  std::shared_ptr<const void> payload;                 // kStorage: owned by the hooks' user

  static PickleRef make(Kind kind) {
    auto n = std::make_shared<PickleNode>();
    n->kind = kind;
    return n;
  }
};

std::string_view kind_name(PickleNode::Kind kind) noexcept;

struct PickleHooks {
  // GLOBAL / STACK_GLOBAL: return the class or function object, or throw for unknown globals.
  std::function<PickleRef(const std::string& module, const std::string& name)> find_class;
  // BINPERSID / PERSID.
  std::function<PickleRef(const PickleRef& pid)> persistent_load;
  // REDUCE and NEWOBJ: callable(*args).
  std::function<PickleRef(const PickleRef& callable, const PickleRef& args)> call;
  // BUILD: object.__setstate__(state); may be empty, then the state is dropped. Returns the object
  // that replaces the top of the stack (usually `object` itself, filled in).
  std::function<PickleRef(const PickleRef& object, const PickleRef& state)> build;
};

// Runs the pickle in `bytes`; `name` (e.g. "model.pt: archive/data.pkl") prefixes errors, which
// also give the opcode and its byte offset. Hook errors propagate with the offset appended.
PickleRef unpickle(std::span<const std::uint8_t> bytes, std::string_view name, const PickleHooks& hooks);

}  // namespace robustcap::io::detail
