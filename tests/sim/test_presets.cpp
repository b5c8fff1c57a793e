// The paper's numbers (section 3) and the settings through which they are overridden.
#include <gtest/gtest.h>

#include <stdexcept>

#include "sim/presets.hpp"

namespace orni::sim {
namespace {

TEST(Presets, CarryThePapersNumbers) {
  const Preset d = preset("direct-sine");
  EXPECT_EQ(d.evolution.ga.population, 100);
  EXPECT_EQ(d.evolution.generations, 200);
  EXPECT_DOUBLE_EQ(d.evolution.ga.mutation_range, 2.0);
  EXPECT_DOUBLE_EQ(d.flight.duration_s, 10.0);
  EXPECT_DOUBLE_EQ(d.flight.dt_s, 0.002);
  EXPECT_NEAR(d.model.total_mass_kg(), 0.050, 1e-12);
  EXPECT_DOUBLE_EQ(d.model.direct.max_torque_Nm, 1.0);
  EXPECT_DOUBLE_EQ(d.model.wing.span_m, 0.70);
  EXPECT_DOUBLE_EQ(d.model.wing.chord_m, 0.30);
  EXPECT_EQ(d.model.actuation, Actuation::direct);
  // The air is still in every preset (BRIEF, "Air is still").
  for (const auto& n : preset_names()) EXPECT_EQ(preset(n).model.aero.frame, AeroFrame::world) << n;

  const Preset cs = preset("cable-sine");
  EXPECT_NEAR(cs.model.total_mass_kg(), 0.250, 1e-12);
  EXPECT_DOUBLE_EQ(cs.model.wing.mass_kg, 0.005);  // the paper gives 15 g wings to Bezier only
  EXPECT_DOUBLE_EQ(cs.model.cable.max_force_N, 6.0);
  EXPECT_DOUBLE_EQ(cs.model.cable.range_m, 0.06);
  EXPECT_DOUBLE_EQ(cs.flight.duration_s, 4.0);
  EXPECT_DOUBLE_EQ(cs.evolution.ga.mutation_range, 1.0);
  EXPECT_EQ(cs.pattern, evolve::PatternKind::sine);

  const Preset cb = preset("cable-bezier");
  EXPECT_NEAR(cb.model.total_mass_kg(), 0.310, 1e-12);
  EXPECT_DOUBLE_EQ(cb.model.wing.mass_kg, 0.015);
  EXPECT_DOUBLE_EQ(cb.model.cable.max_force_N, 50.0);
  EXPECT_DOUBLE_EQ(cb.flight.duration_s, 4.0);
  EXPECT_EQ(cb.pattern, evolve::PatternKind::bezier);
  EXPECT_EQ(cs.evolution.generations, 80);
  EXPECT_EQ(cb.evolution.generations, 73);
  // GA defaults are the paper's: top 40 % mate, bottom 40 % replaced, crossover 80 %, one
  // mutation per genome on average.
  EXPECT_DOUBLE_EQ(d.evolution.ga.parent_fraction, 0.4);
  EXPECT_DOUBLE_EQ(d.evolution.ga.replaced_fraction, 0.4);
  EXPECT_DOUBLE_EQ(d.evolution.ga.crossover_rate, 0.8);
  EXPECT_DOUBLE_EQ(d.evolution.ga.mutations_per_genome, 1.0);
  for (const auto& n : preset_names()) {
    const Preset p = preset(n);
    EXPECT_EQ(p.demo.genes.size(), evolve::gene_count(p.pattern)) << n;
    EXPECT_EQ(evolve::validate(p.demo, evolve::gene_count(p.pattern)), "") << n;
  }
}

TEST(Presets, UnknownNameIsRejectedWithTheKnownOnes) {
  try {
    preset("hover");
    FAIL();
  } catch (const std::invalid_argument& e) {
    EXPECT_NE(std::string(e.what()).find("direct-sine"), std::string::npos);
  }
}

TEST(Settings, OverrideEveryKindOfField) {
  Preset p = preset("direct-sine");
  apply_override(p, "aero.drag_coefficient=1.1");
  apply_override(p, "aero.strips=12");
  apply_override(p, "aero.robofly=true");
  apply_override(p, "aero.model=blade-element");
  apply_override(p, "aero.frame=body");
  apply_override(p, "model.actuation=cable-literal");
  apply_override(p, "flight.start_height_m=-3");
  EXPECT_DOUBLE_EQ(p.model.aero.drag_coefficient, 1.1);
  EXPECT_EQ(p.model.aero.strips, 12);
  EXPECT_TRUE(p.model.aero.robofly);
  EXPECT_EQ(p.model.aero.model, AeroModel::blade_element);
  EXPECT_EQ(p.model.aero.frame, AeroFrame::body);
  EXPECT_EQ(p.model.actuation, Actuation::cable_literal);
  EXPECT_DOUBLE_EQ(p.flight.start_height_m, -3.0);
  // Listing reads back what was set, and every key has a doc line.
  bool seen = false;
  for (const auto& [k, v] : settings(p)) {
    EXPECT_FALSE(setting_doc(k).empty()) << k;
    if (k == "aero.drag_coefficient") {
      EXPECT_EQ(v, "1.1");
      seen = true;
    }
  }
  EXPECT_TRUE(seen);
}

TEST(Settings, BadOverridesAreRejectedAndChangeNothing) {
  const char* bad[] = {"aero.cd=1",           "aero.drag_coefficient=abc",
                       "flight.dt_s=0",       "flight.dt_s=-0.1",
                       "aero.strips=0",       "aero.strips=2.5",
                       "aero.robofly=yes",    "model.actuation=rope",
                       "aero.frame=air",      "aero.frame=",
                       "flight.dt_s",         "=3",
                       "flight.dt_s=nan",     "evolution.population=1"};
  for (const char* b : bad) {
    Preset p = preset("direct-sine");
    const auto before = settings(p);
    EXPECT_THROW(apply_override(p, b), std::invalid_argument) << b;
    EXPECT_EQ(settings(p), before) << b;
  }
}

}  // namespace
}  // namespace orni::sim
