// DBC and Markdown text from the catalogue tables. The layout of every line is fixed here; the
// content comes only from protocols/codec.hpp's introspection (itself from catalogue.def).
#include "tools/dbc.hpp"

#include <cstddef>
#include <cstdint>
#include <cstdio>
#include <sstream>
#include <string>

#include "protocols/codec.hpp"

namespace orni::tools {
namespace {

using proto::FieldInfo;
using proto::MessageInfo;

struct Catalogue {
  const MessageInfo* messages;
  std::size_t count;
};

Catalogue catalogue() {
  Catalogue c{};
  c.messages = proto::all_messages(c.count);
  return c;
}

bool ends_with(std::string_view s, std::string_view suffix) {
  return s.size() > suffix.size() && s.substr(s.size() - suffix.size()) == suffix;
}

bool is_identifier(std::string_view s) {
  if (s.empty()) return false;
  for (std::size_t i = 0; i < s.size(); ++i) {
    const char c = s[i];
    const bool alpha = (c >= 'a' && c <= 'z') || (c >= 'A' && c <= 'Z') || c == '_';
    const bool digit = c >= '0' && c <= '9';
    if (!alpha && !(digit && i > 0)) return false;
  }
  return true;
}

// Printable ASCII without '"' and '\', which a DBC char_string cannot hold.
bool is_dbc_string(std::string_view s) {
  for (char c : s)
    if (c < 0x20 || c > 0x7E || c == '"' || c == '\\') return false;
  return true;
}

const char* node(bool host) { return host ? "Host" : "Rig"; }

std::string hex_id(std::uint16_t id) {
  char buf[8];
  std::snprintf(buf, sizeof buf, "0x%03X", static_cast<unsigned>(id));
  return buf;
}

std::string type_name(const FieldInfo& f) {
  const int width = f.bits <= 8 ? 8 : f.bits <= 16 ? 16 : 32;
  std::string t = (f.is_signed ? "i" : "u") + std::to_string(width);
  if (f.bits != width) t += " (" + std::to_string(f.bits) + " bits)";
  return t;
}

// Markdown table cells: a '|' would end the cell.
std::string cell(std::string_view s) {
  std::string out;
  for (char c : s) {
    if (c == '|') out += '\\';
    out += c;
  }
  return out;
}

const FieldInfo* find_field(const Catalogue& c, std::string_view message, std::string_view field,
                            const MessageInfo** owner) {
  for (std::size_t i = 0; i < c.count; ++i) {
    const MessageInfo& m = c.messages[i];
    if (message != m.name) continue;
    for (std::size_t j = 0; j < m.field_count; ++j) {
      if (field == m.fields[j].name) {
        if (owner != nullptr) *owner = &m;
        return &m.fields[j];
      }
    }
  }
  return nullptr;
}

std::vector<EnumInfo> make_enums() {
  std::vector<EnumInfo> r;
#define ORNI_ENUM(type_, title_, used_in_, name_header_, col1_header_, col2_header_, intro_) \
  r.push_back({#type_, title_, used_in_, name_header_, col1_header_, col2_header_, intro_, "", false, {}});
#define ORNI_VALUE(type_, name_, value_, text_, col1_, col2_) \
  r.back().values.push_back({value_, #name_, text_, col1_, col2_});
#define ORNI_BIT(type_, name_, bit_, text_, col1_, col2_) \
  r.back().bits = true;                                  \
  r.back().values.push_back({bit_, #name_, text_, col1_, col2_});
#define ORNI_ENUM_END(type_, fallback_, outro_) r.back().outro = outro_;
#define ORNI_SIGNAL_VALUES(...)
#include "protocols/enums.def"
#undef ORNI_ENUM
#undef ORNI_VALUE
#undef ORNI_BIT
#undef ORNI_ENUM_END
#undef ORNI_SIGNAL_VALUES
  return r;
}

const EnumInfo* find_enum(std::string_view type) {
  for (const EnumInfo& e : enums())
    if (type == e.type) return &e;
  return nullptr;
}

std::vector<SignalValues> make_signal_values() {
  std::vector<SignalValues> r;
#define ORNI_ENUM(...)
#define ORNI_VALUE(...)
#define ORNI_BIT(...)
#define ORNI_ENUM_END(...)
#define ORNI_SIGNAL_VALUES(message_, field_, type_) r.push_back({#message_, #field_, find_enum(#type_)});
#include "protocols/enums.def"
#undef ORNI_ENUM
#undef ORNI_VALUE
#undef ORNI_BIT
#undef ORNI_ENUM_END
#undef ORNI_SIGNAL_VALUES
  return r;
}

std::string enum_problem(const Catalogue& c) {
  for (const EnumInfo& e : enums()) {
    for (const EnumValue& v : e.values)
      if (v.text[0] == '\0' || !is_dbc_string(v.text))
        return std::string("value name of ") + e.type + "::" + v.name +
               " is empty or has a '\"', '\\' or non-ASCII character";
  }
  for (const SignalValues& sv : signal_values()) {
    const std::string where = std::string(sv.message) + "." + sv.field;
    const FieldInfo* f = find_field(c, sv.message, sv.field, nullptr);
    if (f == nullptr) return "values for " + where + ", which is no field of the catalogue";
    if (sv.type == nullptr || sv.type->bits)
      return "values for " + where + " name no enumeration of values";
    for (const EnumValue& v : sv.type->values)
      if (v.value < f->min || v.value > f->max)
        return std::string(sv.type->type) + "::" + v.name + " = " + std::to_string(v.value) +
               " is outside " + where + "'s range";
  }
  return "";
}

// A table cell's content between its bars: " text " or " " when empty.
std::string padded(std::string_view s) { return s.empty() ? " " : " " + cell(s) + " "; }

}  // namespace

const std::vector<EnumInfo>& enums() {
  static const std::vector<EnumInfo> kEnums = make_enums();
  return kEnums;
}

const std::vector<SignalValues>& signal_values() {
  static const std::vector<SignalValues> kSignals = make_signal_values();
  return kSignals;
}

std::string unit_of(std::string_view name) {
  if (ends_with(name, "_us_per_s")) return "us/s";
  if (ends_with(name, "_mN")) return "mN";
  if (ends_with(name, "_us")) return "us";
  if (ends_with(name, "_ms")) return "ms";
  if (ends_with(name, "_hz")) return "Hz";
  return "";
}

std::string dbc_problem() {
  const Catalogue c = catalogue();
  for (std::size_t i = 0; i < c.count; ++i) {
    const MessageInfo& m = c.messages[i];
    if (!is_identifier(m.name)) return std::string("message name '") + m.name + "' is not an identifier";
    if (!is_dbc_string(m.comment))
      return std::string("comment of ") + m.name + " has a '\"', '\\' or non-ASCII character";
    for (std::size_t j = 0; j < m.field_count; ++j) {
      const FieldInfo& f = m.fields[j];
      if (!is_identifier(f.name))
        return std::string("field name ") + m.name + "." + f.name + " is not an identifier";
      if (!is_dbc_string(f.comment))
        return std::string("comment of ") + m.name + "." + f.name +
               " has a '\"', '\\' or non-ASCII character";
    }
  }
  return enum_problem(c);
}

std::string dbc_text() {
  const Catalogue c = catalogue();
  std::ostringstream o;
  o << "VERSION \"\"\n\n\n";
  o << "NS_ :\n";
  for (const char* ns :
       {"NS_DESC_", "CM_", "BA_DEF_", "BA_", "VAL_", "CAT_DEF_", "CAT_", "FILTER", "BA_DEF_DEF_",
        "EV_DATA_", "ENVVAR_DATA_", "SGTYPE_", "SGTYPE_VAL_", "BA_DEF_SGTYPE_", "BA_SGTYPE_",
        "SIG_TYPE_REF_", "VAL_TABLE_", "SIG_GROUP_", "SIG_VALTYPE_", "SIGTYPE_VALTYPE_",
        "BO_TX_BU_", "BA_DEF_REL_", "BA_REL_", "BA_DEF_DEF_REL_", "BU_SG_REL_", "BU_EV_REL_",
        "BU_BO_REL_", "SG_MUL_VAL_"})
    o << "\t" << ns << "\n";
  o << "\nBS_:\n\nBU_: Host Rig\n\n";
  for (std::size_t i = 0; i < c.count; ++i) {
    const MessageInfo& m = c.messages[i];
    o << "\nBO_ " << m.id << " " << m.name << ": " << static_cast<int>(m.dlc) << " "
      << node(m.from_host) << "\n";
    for (std::size_t j = 0; j < m.field_count; ++j) {
      const FieldInfo& f = m.fields[j];
      o << " SG_ " << f.name << " : " << static_cast<int>(f.start_bit) << "|"
        << static_cast<int>(f.bits) << "@1" << (f.is_signed ? "-" : "+") << " (1,0) [" << f.min
        << "|" << f.max << "] \"" << unit_of(f.name) << "\" " << node(!m.from_host) << "\n";
    }
  }
  o << "\n\n";
  o << "CM_ \"Orni rig wire protocol, generated from protocols/catalogue.def by tools/gen_dbc; "
       "do not edit.\";\n";
  o << "CM_ BU_ Host \"The host: evolution loop and rig controller\";\n";
  o << "CM_ BU_ Rig \"The rig firmware: servos and load cell\";\n";
  for (std::size_t i = 0; i < c.count; ++i) {
    const MessageInfo& m = c.messages[i];
    o << "CM_ BO_ " << m.id << " \"" << m.comment << "\";\n";
    for (std::size_t j = 0; j < m.field_count; ++j)
      o << "CM_ SG_ " << m.id << " " << m.fields[j].name << " \"" << m.fields[j].comment
        << "\";\n";
  }
  for (const SignalValues& sv : signal_values()) {
    const MessageInfo* m = nullptr;
    find_field(c, sv.message, sv.field, &m);
    o << "VAL_ " << m->id << " " << sv.field;
    for (const EnumValue& v : sv.type->values) o << " " << v.value << " \"" << v.text << "\"";
    o << " ;\n";
  }
  return o.str();
}

std::string markdown_enums_text() {
  std::ostringstream o;
  o << kEnumsBegin
    << " from protocols/enums.def; do not edit, regenerate with the regen_dbc target -->\n";
  for (const EnumInfo& e : enums()) {
    o << "\n### " << e.title << " (" << e.used_in << ")\n\n";
    if (e.intro[0] != '\0') o << e.intro << "\n\n";
    const bool col2 = e.col2_header[0] != '\0';
    o << "| " << (e.bits ? "bit" : "value") << " | " << e.name_header << " | " << e.col1_header
      << " |" << (col2 ? std::string(" ") + e.col2_header + " |" : "") << "\n";
    o << "|---|---|---|" << (col2 ? "---|" : "") << "\n";
    for (const EnumValue& v : e.values) {
      o << "| " << v.value << " | `" << v.name << "` |" << padded(v.col1) << "|";
      if (col2) o << padded(v.col2) << "|";
      o << "\n";
    }
    if (e.outro[0] != '\0') o << "\n" << e.outro << "\n";
  }
  o << "\n" << kEnumsEnd << "\n";
  return o.str();
}

std::string markdown_text() {
  const Catalogue c = catalogue();
  std::ostringstream o;
  o << kMarkdownBegin
    << " from protocols/catalogue.def; do not edit, regenerate with the regen_dbc target -->\n\n";
  o << "| id | message | dlc | from → to | what |\n";
  o << "|---|---|---|---|---|\n";
  for (std::size_t i = 0; i < c.count; ++i) {
    const MessageInfo& m = c.messages[i];
    o << "| " << hex_id(m.id) << " | [`" << m.name << "`](#" << m.name << ") | "
      << static_cast<int>(m.dlc) << " | " << (m.from_host ? "host → rig" : "rig → host") << " | "
      << cell(m.comment) << " |\n";
  }
  for (std::size_t i = 0; i < c.count; ++i) {
    const MessageInfo& m = c.messages[i];
    o << "\n### " << m.name << "\n\n";
    o << "Id " << hex_id(m.id) << " (" << m.id << "), dlc " << static_cast<int>(m.dlc) << ", "
      << (m.from_host ? "host → rig" : "rig → host") << ". " << m.comment << ".\n\n";
    o << "| field | start bit | bits | type | range | unit | meaning |\n";
    o << "|---|---|---|---|---|---|---|\n";
    for (std::size_t j = 0; j < m.field_count; ++j) {
      const FieldInfo& f = m.fields[j];
      o << "| `" << f.name << "` | " << static_cast<int>(f.start_bit) << " | "
        << static_cast<int>(f.bits) << " | " << type_name(f) << " | " << f.min << " .. " << f.max
        << " | " << unit_of(f.name) << " | " << cell(f.comment) << " |\n";
    }
  }
  o << "\n" << kMarkdownEnd << "\n";
  return o.str();
}

}  // namespace orni::tools
