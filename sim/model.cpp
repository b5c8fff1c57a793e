#include "sim/model.hpp"

#include <stdexcept>
#include <string>

namespace orni::sim {

std::string_view to_string(Actuation a) {
  switch (a) {
    case Actuation::direct: return "direct";
    case Actuation::cable: return "cable";
    case Actuation::cable_literal: return "cable-literal";
  }
  return "?";
}

std::string_view to_string(AeroModel a) {
  return a == AeroModel::paper ? "paper" : "blade-element";
}

std::string_view to_string(AeroFrame a) { return a == AeroFrame::world ? "world" : "body"; }

Actuation actuation_from_string(std::string_view s) {
  if (s == "direct") return Actuation::direct;
  if (s == "cable") return Actuation::cable;
  if (s == "cable-literal") return Actuation::cable_literal;
  throw std::invalid_argument("unknown actuation '" + std::string(s) +
                              "' (expected direct, cable or cable-literal)");
}

AeroModel aero_model_from_string(std::string_view s) {
  if (s == "paper") return AeroModel::paper;
  if (s == "blade-element") return AeroModel::blade_element;
  throw std::invalid_argument("unknown aerodynamics '" + std::string(s) +
                              "' (expected paper or blade-element)");
}

AeroFrame aero_frame_from_string(std::string_view s) {
  if (s == "world") return AeroFrame::world;
  if (s == "body") return AeroFrame::body;
  throw std::invalid_argument("unknown aerodynamic frame '" + std::string(s) +
                              "' (expected world or body)");
}

std::string_view to_string(Drive d) { return d == Drive::velocity ? "velocity" : "servo-table"; }

Drive drive_from_string(std::string_view s) {
  if (s == "velocity") return Drive::velocity;
  if (s == "servo-table") return Drive::servo_table;
  throw std::invalid_argument("unknown drive '" + std::string(s) +
                              "' (expected velocity or servo-table)");
}

std::string_view to_string(Score s) { return s == Score::free_flight ? "free-flight" : "stand"; }

Score score_from_string(std::string_view s) {
  if (s == "free-flight") return Score::free_flight;
  if (s == "stand") return Score::stand;
  throw std::invalid_argument("unknown score '" + std::string(s) +
                              "' (expected free-flight or stand)");
}

}  // namespace orni::sim
