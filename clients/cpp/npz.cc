#include "clients/cpp/npz.h"

#include <array>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <sstream>

#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"
#include "absl/strings/str_split.h"
#include "absl/strings/strip.h"

namespace cadp {
namespace {

uint32_t Crc32(const std::string& data) {
  static const std::array<uint32_t, 256> table = [] {
    std::array<uint32_t, 256> t{};
    for (uint32_t i = 0; i < 256; ++i) {
      uint32_t c = i;
      for (int k = 0; k < 8; ++k) c = (c & 1) ? 0xEDB88320u ^ (c >> 1) : c >> 1;
      t[i] = c;
    }
    return t;
  }();
  uint32_t c = 0xFFFFFFFFu;
  for (unsigned char b : data) c = table[(c ^ b) & 0xFF] ^ (c >> 8);
  return c ^ 0xFFFFFFFFu;
}

void Put16(std::string* out, uint32_t v) {
  out->push_back(static_cast<char>(v & 0xFF));
  out->push_back(static_cast<char>((v >> 8) & 0xFF));
}
void Put32(std::string* out, uint32_t v) {
  Put16(out, v & 0xFFFF);
  Put16(out, v >> 16);
}

uint64_t Get(const std::string& s, size_t at, int bytes) {
  uint64_t v = 0;
  for (int k = bytes - 1; k >= 0; --k) v = (v << 8) | static_cast<unsigned char>(s[at + k]);
  return v;
}

// Whether [at, at + n) lies inside a buffer of `size` bytes (no overflow for forged offsets).
bool Fits(size_t size, uint64_t at, uint64_t n) { return at <= size && n <= size - at; }

constexpr char kNpyMagic[] = "\x93NUMPY";

const char* Descr(NpyArray::Type t) {
  switch (t) {
    case NpyArray::Type::kFloat32:
      return "<f4";
    case NpyArray::Type::kUint8:
      return "|u1";
    case NpyArray::Type::kInt64:
      return "<i8";
  }
  return "";
}

// The value of `key` in a .npy header dict, up to the next top-level comma or the closing
// brace ("'<f4'", "False", "(3, 4)").
absl::StatusOr<std::string> HeaderValue(const std::string& header, const std::string& key) {
  const std::string quoted = absl::StrCat("'", key, "'");
  size_t at = header.find(quoted);
  if (at == std::string::npos) {
    return absl::InvalidArgumentError(absl::StrCat("npy header has no ", quoted, ": ", header));
  }
  at = header.find(':', at + quoted.size());
  if (at == std::string::npos) return absl::InvalidArgumentError("npy header: missing ':'");
  ++at;
  while (at < header.size() && header[at] == ' ') ++at;
  size_t end = at;
  if (end < header.size() && header[end] == '(') {
    end = header.find(')', end);
    if (end == std::string::npos) return absl::InvalidArgumentError("npy header: open shape");
    ++end;
  } else {
    while (end < header.size() && header[end] != ',' && header[end] != '}') ++end;
  }
  return std::string(absl::StripAsciiWhitespace(header.substr(at, end - at)));
}

}  // namespace

NpyArray NpyArray::Float(std::string name, std::vector<int64_t> shape, std::vector<float> values) {
  NpyArray a;
  a.name = std::move(name);
  a.type = Type::kFloat32;
  a.shape = std::move(shape);
  a.floats = std::move(values);
  return a;
}

NpyArray NpyArray::Bytes(std::string name, std::vector<uint8_t> values) {
  NpyArray a;
  a.name = std::move(name);
  a.type = Type::kUint8;
  a.shape = {static_cast<int64_t>(values.size())};
  a.bytes = std::move(values);
  return a;
}

int64_t NpyArray::size() const {
  int64_t n = 1;
  for (int64_t d : shape) n *= d;
  return n;
}

std::string EncodeNpy(const NpyArray& array) {
  std::string shape;
  for (int64_t d : array.shape) absl::StrAppend(&shape, d, ", ");
  if (array.shape.size() > 1) shape.resize(shape.size() - 2);  // "(3, 4)"; 1-D keeps "(5,)"
  if (array.shape.size() == 1) shape.resize(shape.size() - 1);
  std::string header = absl::StrCat("{'descr': '", Descr(array.type),
                                    "', 'fortran_order': False, 'shape': (", shape, "), }");
  // Magic (6) + version (2) + length (2) + header, padded with spaces to a multiple of 64 and
  // ended by a newline, as numpy writes it.
  const size_t unpadded = 10 + header.size() + 1;
  header.append((64 - unpadded % 64) % 64, ' ');
  header.push_back('\n');
  std::string out(kNpyMagic, 6);
  out.push_back(1);
  out.push_back(0);
  Put16(&out, static_cast<uint32_t>(header.size()));
  out += header;
  switch (array.type) {
    case NpyArray::Type::kFloat32:
      out.append(reinterpret_cast<const char*>(array.floats.data()), array.floats.size() * 4);
      break;
    case NpyArray::Type::kUint8:
      out.append(reinterpret_cast<const char*>(array.bytes.data()), array.bytes.size());
      break;
    case NpyArray::Type::kInt64:
      out.append(reinterpret_cast<const char*>(array.ints.data()), array.ints.size() * 8);
      break;
  }
  return out;
}

absl::StatusOr<NpyArray> DecodeNpy(const std::string& bytes, const std::string& name) {
  auto bad = [&](const std::string& why) {
    return absl::InvalidArgumentError(absl::StrCat("array '", name, "': ", why));
  };
  if (bytes.size() < 10 || bytes.compare(0, 6, kNpyMagic, 6) != 0) return bad("not a .npy array");
  const int major = static_cast<unsigned char>(bytes[6]);
  const size_t len_bytes = major == 1 ? 2 : 4;
  if (major < 1 || major > 3) return bad(absl::StrCat("unsupported .npy version ", major));
  const size_t header_len = Get(bytes, 8, static_cast<int>(len_bytes));
  const size_t data_at = 8 + len_bytes + header_len;
  if (data_at > bytes.size()) return bad("truncated header");
  const std::string header = bytes.substr(8 + len_bytes, header_len);
  NpyArray a;
  a.name = name;
  auto descr = HeaderValue(header, "descr");
  auto fortran = HeaderValue(header, "fortran_order");
  auto shape = HeaderValue(header, "shape");
  if (!descr.ok()) return descr.status();
  if (!fortran.ok()) return fortran.status();
  if (!shape.ok()) return shape.status();
  if (*fortran != "False") return bad("Fortran-order arrays are not supported");
  std::string dims(absl::StripSuffix(absl::StripPrefix(*shape, "("), ")"));
  for (absl::string_view d : absl::StrSplit(dims, ',', absl::SkipWhitespace())) {
    int64_t v;
    if (!absl::SimpleAtoi(absl::StripAsciiWhitespace(d), &v) || v < 0) {
      return bad(absl::StrCat("bad shape ", *shape));
    }
    a.shape.push_back(v);
  }
  // The element count, bounded by the payload (a forged shape must not overflow).
  uint64_t count = 1;
  for (int64_t d : a.shape) {
    if (d != 0 && count > (bytes.size() + 1) / static_cast<uint64_t>(d)) {
      return bad(absl::StrCat("shape ", *shape, " exceeds the payload"));
    }
    count *= static_cast<uint64_t>(d);
  }
  const std::string type = descr->size() >= 2 ? descr->substr(1, descr->size() - 2) : "";
  size_t item = 0;
  if (type == "<f4" || type == "<f8") {
    a.type = NpyArray::Type::kFloat32;
    item = type == "<f4" ? 4 : 8;
  } else if (type == "|u1" || type == "<u1" || type == "|b1") {
    a.type = NpyArray::Type::kUint8;
    item = 1;
  } else if (type == "<i8" || type == "<i4") {
    a.type = NpyArray::Type::kInt64;
    item = type == "<i8" ? 8 : 4;
  } else {
    return bad(absl::StrCat("unsupported dtype ", *descr));
  }
  const size_t n = static_cast<size_t>(count);
  if (bytes.size() - data_at < n * item) {
    return bad(absl::StrCat("payload has ", bytes.size() - data_at, " bytes, shape [",
                            absl::StrJoin(a.shape, ","), "] needs ", n * item));
  }
  const char* p = bytes.data() + data_at;
  if (type == "<f4") {
    a.floats.resize(n);
    if (n > 0) std::memcpy(a.floats.data(), p, n * 4);
  } else if (type == "<f8") {
    a.floats.resize(n);
    for (size_t k = 0; k < n; ++k) {
      double d;
      std::memcpy(&d, p + 8 * k, 8);
      a.floats[k] = static_cast<float>(d);
    }
  } else if (item == 1) {
    a.bytes.assign(p, p + n);
  } else if (type == "<i8") {
    a.ints.resize(n);
    if (n > 0) std::memcpy(a.ints.data(), p, n * 8);
  } else {
    a.ints.resize(n);
    for (size_t k = 0; k < n; ++k) {
      int32_t v;
      std::memcpy(&v, p + 4 * k, 4);
      a.ints[k] = v;
    }
  }
  return a;
}

absl::Status WriteNpz(const std::string& path, const std::vector<NpyArray>& arrays) {
  std::string zip, central;
  uint32_t count = 0;
  for (const NpyArray& array : arrays) {
    const std::string member = absl::StrCat(array.name, ".npy");
    const std::string data = EncodeNpy(array);
    if (data.size() >= 0xFFFFFFFFu || zip.size() >= 0xFFFFFFFFu) {
      return absl::ResourceExhaustedError("policy file over 4 GiB (zip64 is not written)");
    }
    const uint32_t crc = Crc32(data), size = static_cast<uint32_t>(data.size());
    const uint32_t offset = static_cast<uint32_t>(zip.size());
    // The fields the local header and the central directory share, from the flags to the extra
    // field's length: no flags, stored, DOS time 1980-01-01 00:00, no extra field.
    auto put_common = [&](std::string* out) {
      Put16(out, 0);
      Put16(out, 0);
      Put16(out, 0);
      Put16(out, 0x21);
      Put32(out, crc);
      Put32(out, size);
      Put32(out, size);
      Put16(out, static_cast<uint32_t>(member.size()));
      Put16(out, 0);
    };
    // Local file header (version needed 2.0).
    Put32(&zip, 0x04034b50);
    Put16(&zip, 20);
    put_common(&zip);
    zip += member;
    zip += data;
    // Its central directory entry.
    Put32(&central, 0x02014b50);
    Put16(&central, 20);
    Put16(&central, 20);
    put_common(&central);
    Put16(&central, 0);
    Put16(&central, 0);
    Put16(&central, 0);
    Put32(&central, 0644u << 16);
    Put32(&central, offset);
    central += member;
    ++count;
  }
  const uint32_t central_at = static_cast<uint32_t>(zip.size());
  zip += central;
  Put32(&zip, 0x06054b50);
  Put16(&zip, 0);
  Put16(&zip, 0);
  Put16(&zip, count);
  Put16(&zip, count);
  Put32(&zip, static_cast<uint32_t>(central.size()));
  Put32(&zip, central_at);
  Put16(&zip, 0);

  const std::string tmp = path + ".tmp";
  {
    std::ofstream out(tmp, std::ios::binary | std::ios::trunc);
    if (!out) return absl::PermissionDeniedError(absl::StrCat("cannot write ", tmp));
    out.write(zip.data(), static_cast<std::streamsize>(zip.size()));
    out.flush();
    if (!out) return absl::DataLossError(absl::StrCat("short write to ", tmp));
  }
  if (std::rename(tmp.c_str(), path.c_str()) != 0) {
    std::remove(tmp.c_str());
    return absl::PermissionDeniedError(absl::StrCat("cannot rename ", tmp, " to ", path));
  }
  return absl::OkStatus();
}

absl::StatusOr<std::vector<NpyArray>> ReadNpz(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  if (!in) return absl::NotFoundError(absl::StrCat("cannot open ", path));
  std::stringstream buffer;
  buffer << in.rdbuf();
  const std::string zip = buffer.str();
  auto bad = [&](const std::string& why) {
    return absl::InvalidArgumentError(absl::StrCat(path, ": not an .npz archive (", why, ")"));
  };
  // The end-of-central-directory record: the last signature within 22 + 65535 bytes of the end.
  if (zip.size() < 22) return bad("too short");
  size_t eocd = std::string::npos;
  const size_t lowest = zip.size() > 22 + 65535 ? zip.size() - 22 - 65535 : 0;
  for (size_t at = zip.size() - 22 + 1; at-- > lowest;) {
    if (Get(zip, at, 4) == 0x06054b50) {
      eocd = at;
      break;
    }
  }
  if (eocd == std::string::npos) return bad("no end of central directory");
  uint64_t entries = Get(zip, eocd + 10, 2);
  uint64_t central_at = Get(zip, eocd + 16, 4);
  if ((entries == 0xFFFF || central_at == 0xFFFFFFFFu) && eocd >= 20 &&
      Get(zip, eocd - 20, 4) == 0x07064b50) {
    const uint64_t z64 = Get(zip, eocd - 20 + 8, 8);
    if (!Fits(zip.size(), z64, 56) || Get(zip, z64, 4) != 0x06064b50)
      return bad("bad zip64 record");
    entries = Get(zip, z64 + 32, 8);
    central_at = Get(zip, z64 + 48, 8);
  }
  std::vector<NpyArray> out;
  size_t at = central_at;
  for (uint64_t e = 0; e < entries; ++e) {
    if (!Fits(zip.size(), at, 46) || Get(zip, at, 4) != 0x02014b50)
      return bad("bad central directory");
    const uint64_t method = Get(zip, at + 10, 2);
    const uint32_t crc = static_cast<uint32_t>(Get(zip, at + 16, 4));
    uint64_t compressed = Get(zip, at + 20, 4), size = Get(zip, at + 24, 4);
    const size_t name_len = Get(zip, at + 28, 2), extra_len = Get(zip, at + 30, 2),
                 comment_len = Get(zip, at + 32, 2);
    uint64_t local = Get(zip, at + 42, 4);
    if (!Fits(zip.size(), at, 46 + name_len + extra_len + comment_len))
      return bad("truncated central directory");
    const std::string member = zip.substr(at + 46, name_len);
    // Zip64 extended information: the 8-byte values of the fields saturated above, in order.
    const size_t extra_end = at + 46 + name_len + extra_len;
    for (size_t x = at + 46 + name_len; x + 4 <= extra_end;) {
      const uint64_t id = Get(zip, x, 2), len = Get(zip, x + 2, 2);
      if (x + 4 + len > extra_end) return bad("bad extra field");
      if (id == 0x0001) {
        size_t f = x + 4;
        if (size == 0xFFFFFFFFu && f + 8 <= x + 4 + len) size = Get(zip, f, 8), f += 8;
        if (compressed == 0xFFFFFFFFu && f + 8 <= x + 4 + len) compressed = Get(zip, f, 8), f += 8;
        if (local == 0xFFFFFFFFu && f + 8 <= x + 4 + len) local = Get(zip, f, 8), f += 8;
      }
      x += 4 + len;
    }
    at += 46 + name_len + extra_len + comment_len;
    if (method != 0) {
      return absl::UnimplementedError(
          absl::StrCat(path, ": member ", member,
                       " is compressed (np.savez_compressed); write policy files with np.savez"));
    }
    if (!Fits(zip.size(), local, 30) || Get(zip, local, 4) != 0x04034b50)
      return bad("bad local header");
    const uint64_t data_at = local + 30 + Get(zip, local + 26, 2) + Get(zip, local + 28, 2);
    if (!Fits(zip.size(), data_at, size)) {
      return bad(absl::StrCat("member ", member, " is truncated"));
    }
    const std::string data = zip.substr(data_at, size);
    if (Crc32(data) != crc) {
      return absl::DataLossError(absl::StrCat(path, ": member ", member, " fails its CRC check"));
    }
    std::string name(absl::StripSuffix(member, ".npy"));
    auto array = DecodeNpy(data, name);
    if (!array.ok()) return array.status();
    out.push_back(*std::move(array));
  }
  return out;
}

}  // namespace cadp
