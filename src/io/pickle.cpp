#include "io/pickle.h"

#include <cstring>
#include <unordered_map>

#include "io/byte_io.h"
#include "robustcap/base/error.h"

namespace robustcap::io::detail {
namespace {

using Kind = PickleNode::Kind;

// Opcode bytes (CPython Lib/pickle.py).
enum Op : std::uint8_t {
  kMark = '(', kStop = '.', kPop = '0', kPopMark = '1', kDup = '2', kFloat = 'F', kInt = 'I', kBinInt = 'J',
  kBinInt1 = 'K', kLong = 'L', kBinInt2 = 'M', kNone = 'N', kPersId = 'P', kBinPersId = 'Q', kReduce = 'R',
  kString = 'S', kBinString = 'T', kShortBinString = 'U', kUnicode = 'V', kBinUnicode = 'X', kAppend = 'a',
  kBuild = 'b', kGlobal = 'c', kDict = 'd', kEmptyDict = '}', kAppends = 'e', kGet = 'g', kBinGet = 'h',
  kLongBinGet = 'j', kList = 'l', kEmptyList = ']', kPut = 'p', kBinPut = 'q', kLongBinPut = 'r', kSetItem = 's',
  kTuple = 't', kEmptyTuple = ')', kSetItems = 'u', kBinFloat = 'G', kBinBytes = 'B', kShortBinBytes = 'C',
  kProto = 0x80, kNewObj = 0x81, kTuple1 = 0x85, kTuple2 = 0x86, kTuple3 = 0x87, kNewTrue = 0x88,
  kNewFalse = 0x89, kLong1 = 0x8a, kLong4 = 0x8b, kShortBinUnicode = 0x8c, kBinUnicode8 = 0x8d,
  kBinBytes8 = 0x8e, kEmptySet = 0x8f, kAddItems = 0x90, kFrozenSet = 0x91, kNewObjEx = 0x92,
  kStackGlobal = 0x93, kMemoize = 0x94, kFrame = 0x95, kByteArray8 = 0x96,
};

std::string opcode_text(std::uint8_t op) {
  if (op >= 0x20 && op < 0x7f) return std::string("'") + static_cast<char>(op) + "'";
  static const char* hex = "0123456789abcdef";
  return std::string("0x") + hex[op >> 4] + hex[op & 15];
}

class Machine {
 public:
  Machine(std::span<const std::uint8_t> bytes, std::string_view name, const PickleHooks& hooks)
      : bytes_(bytes), name_(name), hooks_(hooks) {}

  PickleRef run() {
    while (true) {
      if (pos_ >= bytes_.size()) {
        op_offset_ = pos_;
        error(ErrorKind::kFormat, "truncated pickle: no STOP opcode before the end");
      }
      op_offset_ = pos_;
      op_ = bytes_[pos_++];
      if (op_ == kStop) {
        if (stack_.empty()) error(ErrorKind::kFormat, "STOP with an empty stack");
        return stack_.back();
      }
      try {
        step();
      } catch (const Error& e) {
        if (in_hook_) {
          in_hook_ = false;
          throw Error(e.kind(), std::string(e.what()) + " (at offset " + std::to_string(op_offset_) +
                                    ", opcode " + opcode_text(op_) + ")");
        }
        throw;
      }
    }
  }

 private:
  [[noreturn]] void error(ErrorKind kind, const std::string& message) const {
    throw Error(kind, name_ + ": " + message + " at offset " + std::to_string(op_offset_) + " (opcode " +
                          opcode_text(op_) + ")");
  }

  std::span<const std::uint8_t> take(std::uint64_t n) {
    if (n > bytes_.size() - pos_) {
      error(ErrorKind::kFormat, "truncated pickle: needs " + std::to_string(n) + " bytes, " +
                                    std::to_string(bytes_.size() - pos_) + " left");
    }
    const auto out = bytes_.subspan(pos_, static_cast<std::size_t>(n));
    pos_ += static_cast<std::size_t>(n);
    return out;
  }
  template <typename T>
  T take_le() {
    return load_le<T>(take(sizeof(T)).data());
  }
  std::string take_line() {
    std::size_t end = pos_;
    while (end < bytes_.size() && bytes_[end] != '\n') ++end;
    if (end >= bytes_.size()) error(ErrorKind::kFormat, "truncated pickle: unterminated text argument");
    std::string line(reinterpret_cast<const char*>(bytes_.data() + pos_), end - pos_);
    pos_ = end + 1;
    return line;
  }

  PickleRef pop() {
    if (stack_.empty() || (!marks_.empty() && stack_.size() <= marks_.back())) error(ErrorKind::kFormat, "stack underflow");
    PickleRef v = std::move(stack_.back());
    stack_.pop_back();
    return v;
  }
  PickleRef& top() {
    if (stack_.empty()) error(ErrorKind::kFormat, "stack underflow");
    return stack_.back();
  }
  std::vector<PickleRef> pop_mark() {
    if (marks_.empty()) error(ErrorKind::kFormat, "no MARK on the stack");
    const std::size_t mark = marks_.back();
    marks_.pop_back();
    std::vector<PickleRef> items(std::make_move_iterator(stack_.begin() + static_cast<std::ptrdiff_t>(mark)),
                                 std::make_move_iterator(stack_.end()));
    stack_.resize(mark);
    return items;
  }
  void push(PickleRef v) { stack_.push_back(std::move(v)); }

  static PickleRef make_int(std::int64_t v) {
    auto n = PickleNode::make(Kind::kInt);
    n->integer = v;
    return n;
  }
  static PickleRef make_bool(bool v) {
    auto n = PickleNode::make(Kind::kBool);
    n->flag = v;
    return n;
  }
  static PickleRef make_text(Kind kind, std::span<const std::uint8_t> bytes) {
    auto n = PickleNode::make(kind);
    n->text.assign(reinterpret_cast<const char*>(bytes.data()), bytes.size());
    return n;
  }
  static PickleRef make_tuple(std::vector<PickleRef> items) {
    auto n = PickleNode::make(Kind::kTuple);
    n->items = std::move(items);
    return n;
  }

  // Little-endian two's complement of `n` bytes (LONG1 / LONG4); larger than 64 bits is refused.
  PickleRef make_long(std::span<const std::uint8_t> bytes) {
    if (bytes.empty()) return make_int(0);
    if (bytes.size() > 8) error(ErrorKind::kUnsupported, "integer wider than 64 bits");
    std::uint64_t v = 0;
    for (std::size_t k = 0; k < bytes.size(); ++k) v |= static_cast<std::uint64_t>(bytes[k]) << (8 * k);
    if (bytes.size() < 8 && (bytes.back() & 0x80)) v |= ~std::uint64_t{0} << (8 * bytes.size());
    return make_int(static_cast<std::int64_t>(v));
  }

  PickleRef parse_decimal(std::string text) {
    if (!text.empty() && text.back() == 'L') text.pop_back();
    try {
      std::size_t used = 0;
      const long long v = std::stoll(text, &used);
      if (used != text.size()) throw std::invalid_argument(text);
      return make_int(v);
    } catch (const std::exception&) {
      error(ErrorKind::kFormat, "bad integer literal '" + text + "'");
    }
  }

  void memo_put(std::uint64_t index) {
    if (stack_.empty()) error(ErrorKind::kFormat, "memoising with an empty stack");
    memo_[index] = stack_.back();
  }
  void memo_get(std::uint64_t index) {
    const auto it = memo_.find(index);
    if (it == memo_.end()) error(ErrorKind::kFormat, "memo key " + std::to_string(index) + " was never stored");
    push(it->second);
  }

  void set_items(const PickleRef& dict, std::vector<PickleRef>& kv) {
    if (dict->kind != Kind::kDict) error(ErrorKind::kFormat, std::string("SETITEM(S) on a ") + std::string(kind_name(dict->kind)));
    if (kv.size() % 2 != 0) error(ErrorKind::kFormat, "SETITEMS with an odd number of items");
    for (std::size_t k = 0; k < kv.size(); k += 2) {
      // Python dict semantics: a repeated key replaces the value, keeping the first position.
      bool replaced = false;
      if (kv[k]->kind == Kind::kString || kv[k]->kind == Kind::kInt) {
        for (auto& [key, value] : dict->pairs) {
          if (key->kind == kv[k]->kind && key->text == kv[k]->text && key->integer == kv[k]->integer) {
            value = kv[k + 1];
            replaced = true;
            break;
          }
        }
      }
      if (!replaced) dict->pairs.emplace_back(kv[k], kv[k + 1]);
    }
  }
  void append_items(const PickleRef& list, std::vector<PickleRef>& items) {
    if (list->kind != Kind::kList) error(ErrorKind::kFormat, std::string("APPEND(S) on a ") + std::string(kind_name(list->kind)));
    for (auto& item : items) list->items.push_back(std::move(item));
  }

  template <typename F>
  PickleRef hook(F&& f) {
    in_hook_ = true;
    PickleRef out = f();
    in_hook_ = false;
    if (!out) error(ErrorKind::kFormat, "hook returned nothing");
    return out;
  }

  void step() {
    switch (op_) {
      case kProto: {
        const std::uint8_t version = take(1)[0];
        if (version > 5) error(ErrorKind::kUnsupported, "pickle protocol " + std::to_string(version) + " (expected 2 to 5)");
        break;
      }
      case kFrame: take(8); break;  // framing only groups opcodes; the data follows inline
      case kMark: marks_.push_back(stack_.size()); break;
      case kPop:
        if (!marks_.empty() && marks_.back() == stack_.size()) marks_.pop_back();
        else pop();
        break;
      case kPopMark: pop_mark(); break;
      case kDup: push(top()); break;
      case kNone: push(PickleNode::make(Kind::kNone)); break;
      case kNewTrue: push(make_bool(true)); break;
      case kNewFalse: push(make_bool(false)); break;
      case kBinInt: push(make_int(take_le<std::int32_t>())); break;
      case kBinInt1: push(make_int(take(1)[0])); break;
      case kBinInt2: push(make_int(take_le<std::uint16_t>())); break;
      case kLong1: {
        const std::uint8_t n = take(1)[0];
        push(make_long(take(n)));
        break;
      }
      case kLong4: {
        const std::int32_t n = take_le<std::int32_t>();
        if (n < 0) error(ErrorKind::kFormat, "negative LONG4 length");
        push(make_long(take(static_cast<std::uint64_t>(n))));
        break;
      }
      case kInt: {
        const std::string line = take_line();
        if (line == "01") push(make_bool(true));
        else if (line == "00") push(make_bool(false));
        else push(parse_decimal(line));
        break;
      }
      case kLong: push(parse_decimal(take_line())); break;
      case kBinFloat: {
        // BINFLOAT is the one big-endian field in the pickle format.
        const auto b = take(8);
        std::uint64_t bits = 0;
        for (int k = 0; k < 8; ++k) bits = (bits << 8) | b[k];
        auto n = PickleNode::make(Kind::kFloat);
        std::memcpy(&n->real, &bits, 8);
        push(n);
        break;
      }
      case kFloat: {
        const std::string line = take_line();
        auto n = PickleNode::make(Kind::kFloat);
        try {
          n->real = std::stod(line);
        } catch (const std::exception&) {
          error(ErrorKind::kFormat, "bad float literal '" + line + "'");
        }
        push(n);
        break;
      }
      case kBinUnicode: push(make_text(Kind::kString, take(take_le<std::uint32_t>()))); break;
      case kShortBinUnicode: push(make_text(Kind::kString, take(take(1)[0]))); break;
      case kBinUnicode8: push(make_text(Kind::kString, take(take_le<std::uint64_t>()))); break;
      case kBinString: {
        const std::int32_t n = take_le<std::int32_t>();
        if (n < 0) error(ErrorKind::kFormat, "negative BINSTRING length");
        push(make_text(Kind::kString, take(static_cast<std::uint64_t>(n))));
        break;
      }
      case kShortBinString: push(make_text(Kind::kString, take(take(1)[0]))); break;
      case kUnicode: {
        const std::string line = take_line();
        push(make_text(Kind::kString, std::span(reinterpret_cast<const std::uint8_t*>(line.data()), line.size())));
        break;
      }
      case kString: {
        std::string line = take_line();
        if (line.size() < 2 || (line.front() != '\'' && line.front() != '"') || line.back() != line.front()) {
          error(ErrorKind::kFormat, "bad STRING literal");
        }
        line = line.substr(1, line.size() - 2);
        push(make_text(Kind::kString, std::span(reinterpret_cast<const std::uint8_t*>(line.data()), line.size())));
        break;
      }
      case kBinBytes: push(make_text(Kind::kBytes, take(take_le<std::uint32_t>()))); break;
      case kShortBinBytes: push(make_text(Kind::kBytes, take(take(1)[0]))); break;
      case kBinBytes8: push(make_text(Kind::kBytes, take(take_le<std::uint64_t>()))); break;
      case kByteArray8: push(make_text(Kind::kBytes, take(take_le<std::uint64_t>()))); break;  // in-band buffers
      case kEmptyDict: push(PickleNode::make(Kind::kDict)); break;
      case kEmptyList: push(PickleNode::make(Kind::kList)); break;
      case kEmptyTuple: push(make_tuple({})); break;
      case kEmptySet: push(PickleNode::make(Kind::kList)); break;  // sets become lists
      case kTuple: push(make_tuple(pop_mark())); break;
      case kFrozenSet: {
        auto n = PickleNode::make(Kind::kList);
        n->items = pop_mark();
        push(n);
        break;
      }
      case kTuple1: {
        auto a = pop();
        push(make_tuple({a}));
        break;
      }
      case kTuple2: {
        auto b = pop();
        auto a = pop();
        push(make_tuple({a, b}));
        break;
      }
      case kTuple3: {
        auto c = pop();
        auto b = pop();
        auto a = pop();
        push(make_tuple({a, b, c}));
        break;
      }
      case kList: {
        auto n = PickleNode::make(Kind::kList);
        n->items = pop_mark();
        push(n);
        break;
      }
      case kDict: {
        auto items = pop_mark();
        auto n = PickleNode::make(Kind::kDict);
        set_items(n, items);
        push(n);
        break;
      }
      case kAppend: {
        std::vector<PickleRef> item{pop()};
        append_items(top(), item);
        break;
      }
      case kAppends:
      case kAddItems: {
        auto items = pop_mark();
        append_items(top(), items);
        break;
      }
      case kSetItem: {
        auto value = pop();
        auto key = pop();
        std::vector<PickleRef> kv{key, value};
        set_items(top(), kv);
        break;
      }
      case kSetItems: {
        auto kv = pop_mark();
        set_items(top(), kv);
        break;
      }
      case kBinPut: memo_put(take(1)[0]); break;
      case kLongBinPut: memo_put(take_le<std::uint32_t>()); break;
      case kPut: memo_put(static_cast<std::uint64_t>(parse_decimal(take_line())->integer)); break;
      case kMemoize: memo_put(memo_.size()); break;
      case kBinGet: memo_get(take(1)[0]); break;
      case kLongBinGet: memo_get(take_le<std::uint32_t>()); break;
      case kGet: memo_get(static_cast<std::uint64_t>(parse_decimal(take_line())->integer)); break;
      case kGlobal: {
        const std::string module = take_line();
        const std::string name = take_line();
        push(hook([&] { return hooks_.find_class(module, name); }));
        break;
      }
      case kStackGlobal: {
        auto name = pop();
        auto module = pop();
        if (module->kind != Kind::kString || name->kind != Kind::kString) {
          error(ErrorKind::kFormat, "STACK_GLOBAL expects two strings");
        }
        push(hook([&] { return hooks_.find_class(module->text, name->text); }));
        break;
      }
      case kPersId: {
        const std::string line = take_line();
        auto pid = make_text(Kind::kString, std::span(reinterpret_cast<const std::uint8_t*>(line.data()), line.size()));
        push(hook([&] { return hooks_.persistent_load(pid); }));
        break;
      }
      case kBinPersId: {
        auto pid = pop();
        push(hook([&] { return hooks_.persistent_load(pid); }));
        break;
      }
      case kReduce:
      case kNewObj: {
        auto args = pop();
        auto callable = pop();
        if (args->kind != Kind::kTuple) error(ErrorKind::kFormat, std::string("arguments are a ") + std::string(kind_name(args->kind)) + ", expected a tuple");
        push(hook([&] { return hooks_.call(callable, args); }));
        break;
      }
      case kNewObjEx: {
        auto kwargs = pop();
        auto args = pop();
        auto callable = pop();
        if (args->kind != Kind::kTuple) error(ErrorKind::kFormat, "NEWOBJ_EX arguments are not a tuple");
        if (kwargs->kind != Kind::kDict || !kwargs->pairs.empty()) {
          error(ErrorKind::kUnsupported, "NEWOBJ_EX with keyword arguments");
        }
        push(hook([&] { return hooks_.call(callable, args); }));
        break;
      }
      case kBuild: {
        // BUILD sets instance attributes (__setstate__). Without a hook it is dropped: the objects
        // torch checkpoints hold keep no data there that we expose (e.g. OrderedDict._metadata).
        auto state = pop();
        auto object = top();
        if (hooks_.build) {
          auto built = hook([&] { return hooks_.build(object, state); });
          stack_.back() = built;
        }
        break;
      }
      default: error(ErrorKind::kUnsupported, "unsupported pickle opcode");
    }
  }

  std::span<const std::uint8_t> bytes_;
  std::string name_;
  const PickleHooks& hooks_;
  std::size_t pos_ = 0;
  std::size_t op_offset_ = 0;
  std::uint8_t op_ = 0;
  bool in_hook_ = false;
  std::vector<PickleRef> stack_;
  std::vector<std::size_t> marks_;
  std::unordered_map<std::uint64_t, PickleRef> memo_;
};

}  // namespace

std::string_view kind_name(PickleNode::Kind kind) noexcept {
  switch (kind) {
    case Kind::kNone: return "None";
    case Kind::kBool: return "bool";
    case Kind::kInt: return "int";
    case Kind::kFloat: return "float";
    case Kind::kString: return "str";
    case Kind::kBytes: return "bytes";
    case Kind::kList: return "list";
    case Kind::kTuple: return "tuple";
    case Kind::kDict: return "dict";
    case Kind::kGlobal: return "global";
    case Kind::kTensor: return "tensor";
    case Kind::kStorage: return "storage";
  }
  return "?";
}

PickleRef unpickle(std::span<const std::uint8_t> bytes, std::string_view name, const PickleHooks& hooks) {
  return Machine(bytes, name, hooks).run();
}

}  // namespace robustcap::io::detail
