// Solver options (solvers/options.cpp): "key=value" assignments parsed against a solver's declaration, with
// its defaults, and refused with the accepted keys, choices or range; and the typed options (OptionTable;
// docs/options.md): each registered solver's struct is the CLI's declaration (defaults, keys), converts to
// "key=value" and back without loss, refuses what --opt refuses with the same message, and solves bit for bit
// as the strings do.
#include <gtest/gtest.h>

#include <cmath>
#include <functional>
#include <limits>
#include <map>
#include <string>
#include <vector>

#include "magbench/solvers/als.hpp"
#include "magbench/solvers/ardupilot.hpp"
#include "magbench/solvers/buffer.hpp"
#include "magbench/solvers/ellipsoid.hpp"
#include "magbench/solvers/external.hpp"
#include "magbench/solvers/iterative.hpp"
#include "magbench/solvers/ml.hpp"
#include "magbench/solvers/motioncal.hpp"
#include "magbench/solvers/nonlinear.hpp"
#include "magbench/solvers/options.hpp"
#include "magbench/solvers/px4.hpp"
#include "magbench/solvers/registry.hpp"
#include "magbench/solvers/robust.hpp"
#include "magbench/solvers/twostep.hpp"
#include "tests/solver_support.hpp"

namespace magbench {
namespace {

TEST(Options, ParsedAgainstTheDeclaration) {
  const std::vector<OptionSpec> specs = {
      {"update", OptionSpec::Kind::kChoice, "consistent", "offset update", {"consistent", "literal"}, 0, 0, ""},
      {"window", OptionSpec::Kind::kInteger, "10", "window size", {}, 10, 1000, ""},
      {"scale", OptionSpec::Kind::kReal, "1.5", "loss scale", {}, 0, 1e9, "auto"}};
  const OptionValues defaults = OptionValues::parse(specs, {}, "m");
  EXPECT_EQ(defaults.text("update"), "consistent");
  EXPECT_EQ(defaults.integer("window"), 10);
  const OptionValues given = OptionValues::parse(specs, {"update=literal", "window=20", "scale=0.25"}, "m");
  EXPECT_EQ(given.text("update"), "literal");
  EXPECT_EQ(given.integer("window"), 20);
  EXPECT_EQ(given.real("scale"), 0.25);
  EXPECT_TRUE(OptionValues::parse(specs, {"scale=auto"}, "m").is_special("scale", specs[2]));
  const auto message = [&](const std::string& assignment) {
    try {
      OptionValues::parse(specs, {assignment}, "m");
    } catch (const InputError& e) {
      return std::string(e.what());
    }
    return std::string("no error");
  };
  EXPECT_TRUE(contains(message("nope=1"), "method 'm' has no option 'nope'; its options: update, window, scale"));
  EXPECT_TRUE(contains(message("update=both"), "expected one of consistent, literal"));
  EXPECT_TRUE(contains(message("window=9"), "a whole number in [10, 1000]"));
  EXPECT_TRUE(contains(message("window=12.5"), "a whole number"));
  EXPECT_TRUE(contains(message("scale=abc"), "a number in [0, 1000000000] or auto"));
  EXPECT_TRUE(contains(message("update"), "expected update=VALUE"));
  EXPECT_TRUE(contains(message("x=1"), "method 'm' has no option 'x'"));
}

// The message OptionValues::parse throws for these assignments, or "" when it accepts them.
std::string parse_refusal(const std::vector<OptionSpec>& specs, const std::vector<std::string>& assignments,
                          const std::string& solver) {
  try {
    OptionValues::parse(specs, assignments, solver);
  } catch (const InputError& e) {
    return e.what();
  }
  return {};
}

// The typed struct's functions, erased, for the registry-wide checks below.
struct TypedHandle {
  std::function<std::vector<OptionSpec>()> specs;
  // Every key: the default struct read from the default values, as a solve reads it, equals T{}.
  std::function<bool(const OptionValues&, const SolverOptions&)> reads_defaults;
  // The struct read from `values`, written back as assignments.
  std::function<std::vector<std::string>(const OptionValues&)> reread;
  // Round trip values -> struct -> SolverOptions -> OptionValues (against `solver`) -> struct.
  std::function<bool(const OptionValues&, const Solver&)> round_trips;
};

template <class T>
TypedHandle handle() {
  TypedHandle h;
  h.specs = [] { return T::table().specs(); };
  h.reads_defaults = [](const OptionValues& values, const SolverOptions& options) {
    return typed_options<T>(values, options) == T{};
  };
  h.reread = [](const OptionValues& values) { return T::table().assignments(T::table().read(values)); };
  h.round_trips = [](const OptionValues& values, const Solver& solver) {
    SolverOptions common;
    const T typed = typed_options<T>(values, common);
    SolverOptions options;
    set_method_options(options, typed);
    const OptionValues parsed =
        OptionValues::parse(solver.accepted_option_specs(), options.method_options, solver.name());
    return typed_options<T>(parsed, options) == typed;
  };
  return h;
}

// Every registered solver that has options, by name, with its typed struct.
const std::map<std::string, TypedHandle>& typed_structs() {
  static const std::map<std::string, TypedHandle> structs = {
      {"ellipsoid", handle<EllipsoidOptions>()},
      {"als", handle<AlsOptions>()},
      {"iterative", handle<IterativeOptions>()},
      {"twostep", handle<TwoStepOptions>()},
      {"ceres", handle<CeresOptions>()},
      {"ml", handle<MlOptions>()},
      {"robust", handle<RobustOptions>()},
      {"ardupilot", handle<ArduPilotOptions>()},
      {"px4", handle<Px4Options>()},
      {"motioncal", handle<MotionCalOptions>()},
  };
  return structs;
}

void expect_same_specs(const std::vector<OptionSpec>& a, const std::vector<OptionSpec>& b, const std::string& who) {
  ASSERT_EQ(a.size(), b.size()) << who;
  for (std::size_t i = 0; i < a.size(); ++i) {
    EXPECT_EQ(a[i].key, b[i].key) << who;
    EXPECT_EQ(a[i].kind, b[i].kind) << who << " " << a[i].key;
    EXPECT_EQ(a[i].default_value, b[i].default_value) << who << " " << a[i].key;
    EXPECT_EQ(a[i].description, b[i].description) << who << " " << a[i].key;
    EXPECT_EQ(a[i].choices, b[i].choices) << who << " " << a[i].key;
    EXPECT_EQ(a[i].minimum, b[i].minimum) << who << " " << a[i].key;
    EXPECT_EQ(a[i].maximum, b[i].maximum) << who << " " << a[i].key;
    EXPECT_EQ(a[i].special, b[i].special) << who << " " << a[i].key;
  }
}

// Values a key accepts: each choice; the bounds, a value between and the special word of a number.
std::vector<std::string> accepted_values(const OptionSpec& spec) {
  if (spec.kind == OptionSpec::Kind::kChoice) return spec.choices;
  std::vector<std::string> values = {option_text(spec.minimum), option_text(spec.maximum)};
  const double between = spec.kind == OptionSpec::Kind::kInteger ? std::floor((spec.minimum + spec.maximum) / 3.0)
                                                                 : spec.minimum + (spec.maximum - spec.minimum) / 3.0;
  values.push_back(option_text(between));
  if (!spec.special.empty()) values.push_back(spec.special);
  return values;
}

TEST(OptionsTyped, EverySolverWithOptionsHasAStructThatIsItsDeclaration) {
  for (const auto& solver : registered_solvers()) {
    const std::vector<OptionSpec> specs = solver->option_specs();
    const auto it = typed_structs().find(solver->name());
    if (specs.empty()) {
      EXPECT_EQ(it, typed_structs().end()) << solver->name() << " has no options but a struct";
      continue;
    }
    ASSERT_NE(it, typed_structs().end()) << solver->name() << " has options but no typed struct";
    expect_same_specs(it->second.specs(), specs, solver->name());
    // The declared defaults read back as the struct's own defaults, the common stopping test included
    // (TwoStepOptions::step_tolerance is SolverOptions' tolerance, ...).
    const OptionValues defaults = OptionValues::parse(solver->accepted_option_specs(), {}, solver->name());
    EXPECT_TRUE(it->second.reads_defaults(defaults, SolverOptions{})) << solver->name();
  }
  expect_same_specs(EmbeddedOptions::table().specs(), embedded_option_specs(), "embedded");
  EXPECT_EQ(EmbeddedOptions::table().read(OptionValues::parse(embedded_option_specs(), {}, "m")), EmbeddedOptions{});
  expect_same_specs(ExternalOptions::table().specs(), external_option_specs(), "external");
}

// The defaults written in the structs are the documented ones (docs/options.md), and the CLI's texts.
TEST(OptionsTyped, DefaultsAreTheDocumentedValues) {
  const IterativeOptions iterative;
  EXPECT_EQ(iterative.window_size, 20);
  EXPECT_FALSE(iterative.max_iterations);
  EXPECT_FALSE(iterative.increment_tolerance);
  EXPECT_EQ(TwoStepOptions{}.step_tolerance, SolverOptions{}.tolerance);
  EXPECT_EQ(TwoStepOptions{}.max_iterations, SolverOptions{}.max_iterations);
  EXPECT_EQ(CeresOptions{}.parameter_tolerance, 1e-10);
  EXPECT_EQ(MlOptions{}.max_iterations, 200);
  EXPECT_EQ(ArduPilotOptions{}.fitness_mG, 16.0);
  EXPECT_EQ(Px4Options{}.initial_radius, 0.2);
  EXPECT_EQ(ExternalOptions{}.timeout_s, 60.0);
  const std::vector<OptionSpec> specs = Px4Options::table().specs();
  EXPECT_EQ(specs[0].default_value, "0.2");
  EXPECT_EQ(AlsOptions::table().specs()[0].default_value, "estimate");
  EXPECT_EQ(ArduPilotOptions::table().specs()[1].default_value, "1800");
}

// Every accepted value of every key, read into the struct, writes back as the same value (its enum's
// order is its choices'), and survives struct -> SolverOptions -> OptionValues -> struct.
TEST(OptionsTyped, EveryValueRoundTripsThroughTheStruct) {
  for (const auto& [name, typed] : typed_structs()) {
    const Solver& solver = find_solver(name);
    const std::vector<OptionSpec> specs = solver.accepted_option_specs();
    for (const OptionSpec& spec : solver.option_specs()) {
      for (const std::string& value : accepted_values(spec)) {
        const std::string assignment = spec.key + "=" + value;
        const OptionValues values = OptionValues::parse(specs, {assignment}, name);
        const std::vector<std::string> written = typed.reread(values);
        if (value == spec.default_value) {
          EXPECT_TRUE(written.empty()) << assignment;
        } else {
          ASSERT_EQ(written.size(), 1u) << assignment;
          // The same text, or one that reads as the same number ("1e300" is written "1e+300").
          EXPECT_EQ(OptionValues::parse(specs, written, name).all(), values.all()) << assignment;
        }
        EXPECT_TRUE(typed.round_trips(values, solver)) << assignment;
      }
    }
  }
}

TEST(OptionsTyped, StructsBecomeAssignmentsAndBack) {
  IterativeOptions iterative;
  iterative.update = IterativeOptions::Update::kLiteral;
  iterative.window = IterativeOptions::Window::kStream;
  iterative.window_size = 50;
  iterative.strict = true;
  iterative.space = IterativeOptions::Space::kSamples;
  iterative.max_iterations = 30;
  iterative.increment_tolerance = 1e-8;
  EmbeddedOptions embedded;
  embedded.precision = Precision::kFloat;
  embedded.buffer = 300;
  embedded.buffer_policy = EmbeddedOptions::BufferPolicy::kReservoir;
  SolverOptions options;
  options.method_options = {"window=all", "buffer=10"};  // replaced, not doubled
  set_method_options(options, iterative);
  set_method_options(options, embedded);
  EXPECT_EQ(options.method_options,
            (std::vector<std::string>{"update=literal", "window=stream", "window_size=50", "strict=on", "space=samples",
                                      "max_iterations=30", "tolerance=1e-08", "precision=float", "buffer=300",
                                      "buffer_policy=reservoir"}));
  const IterativeSolver solver;
  const OptionValues values = OptionValues::parse(solver.accepted_option_specs(), options.method_options, "iterative");
  EXPECT_EQ(typed_options<IterativeOptions>(values, options), iterative);
  EXPECT_EQ(typed_options<EmbeddedOptions>(values, options), embedded);

  // A struct that owns the common stopping test writes it to SolverOptions, not to a key.
  TwoStepOptions twostep;
  twostep.sigma = 0.25;
  twostep.step_tolerance = 1e-6;
  twostep.max_iterations = 7;
  SolverOptions common;
  set_method_options(common, twostep);
  EXPECT_EQ(common.method_options, std::vector<std::string>{"sigma=0.25"});
  EXPECT_EQ(common.tolerance, 1e-6);
  EXPECT_EQ(common.max_iterations, 7);
  EXPECT_EQ(typed_options<TwoStepOptions>(
                OptionValues::parse(TwoStepSolver().accepted_option_specs(), common.method_options, "twostep"), common),
            twostep);
}

// IsValid refuses what --opt refuses, with its message.
TEST(OptionsTyped, IsValidRefusesWhatTheParserRefusesWithItsMessage) {
  const auto expect_refused = [](const auto& typed, const std::vector<OptionSpec>& specs, const std::string& assignment,
                                 const std::string& solver) {
    std::string why;
    EXPECT_FALSE(typed.IsValid(&why)) << assignment;
    EXPECT_FALSE(typed.IsValid(nullptr)) << assignment;
    const std::string message = parse_refusal(specs, {assignment}, solver);
    EXPECT_FALSE(message.empty()) << assignment;
    EXPECT_EQ(why, message) << assignment;
  };
  const auto specs = [](const char* name) { return find_solver(name).accepted_option_specs(); };
  {
    IterativeOptions o;
    EXPECT_TRUE(o.IsValid(nullptr));
    o.window_size = 9;
    expect_refused(o, specs("iterative"), "window_size=9", "iterative");
    o = {};
    o.increment_tolerance = 2.0;
    expect_refused(o, specs("iterative"), "tolerance=2", "iterative");
    o = {};
    o.max_iterations = 0;
    expect_refused(o, specs("iterative"), "max_iterations=0", "iterative");
    o = {};
    o.window = static_cast<IterativeOptions::Window>(5);  // no such choice
    expect_refused(o, specs("iterative"), "window=5", "iterative");
  }
  {
    AlsOptions o;
    o.sigma = -1.0;
    expect_refused(o, specs("als"), "sigma=-1", "als");
    o.sigma = std::numeric_limits<double>::quiet_NaN();
    expect_refused(o, specs("als"), "sigma=nan", "als");
  }
  {
    EllipsoidOptions o;
    o.li_k = 3.5;
    expect_refused(o, specs("ellipsoid"), "li_k=3.5", "ellipsoid");
  }
  {
    CeresOptions o;
    o.init = "nonesuch";
    expect_refused(o, specs("ceres"), "init=nonesuch", "ceres");
    o = {};
    o.init = "ceres";  // not itself
    expect_refused(o, specs("ceres"), "init=ceres", "ceres");
    o = {};
    o.loss_scale = 0.0;
    expect_refused(o, specs("ceres"), "loss_scale=0", "ceres");
  }
  {
    MlOptions o;
    o.init = "ardupilot";  // a firmware emulation is no start
    expect_refused(o, specs("ml"), "init=ardupilot", "ml");
  }
  {
    ArduPilotOptions o;
    o.offset_max_mG = 40000;
    expect_refused(o, specs("ardupilot"), "offset_max_mG=40000", "ardupilot");
    o = {};
    o.fitness_mG = 0.0;
    expect_refused(o, specs("ardupilot"), "fitness_mG=0", "ardupilot");
  }
  {
    Px4Options o;
    o.sides = 7;
    expect_refused(o, specs("px4"), "sides=7", "px4");
  }
  {
    MotionCalOptions o;
    o.display_every = 0;
    expect_refused(o, specs("motioncal"), "display_every=0", "motioncal");
  }
  {
    ExternalOptions o;
    o.timeout_s = 0.0;
    expect_refused(o, external_option_specs(), "timeout_s=0", "external:x");
    EmbeddedOptions e;
    e.buffer = 0;
    expect_refused(e, embedded_option_specs(), "buffer=0", "als");
  }
}

TEST(OptionsTyped, StoppingTestsAreCheckedWhereTheyLive) {
  TwoStepOptions twostep;
  twostep.step_tolerance = -1.0;
  std::string why;
  EXPECT_FALSE(twostep.IsValid(&why));
  EXPECT_EQ(why, "step_tolerance: '-1' is not allowed: expected a number in [0, 1]");
  CeresOptions ceres;
  ceres.max_iterations = 0;
  EXPECT_FALSE(ceres.IsValid(&why));
  EXPECT_EQ(why, "max_iterations: '0' is not allowed: expected a whole number in [1, 1000000000]");
  ceres.max_iterations = 1;
  EXPECT_TRUE(ceres.IsValid(&why));
}

// A policy without a buffer: the message solve() gives for the assignment.
TEST(OptionsTyped, EmbeddedPolicyNeedsABuffer) {
  EmbeddedOptions embedded;
  embedded.buffer_policy = EmbeddedOptions::BufferPolicy::kMotionCal;
  std::string why;
  EXPECT_FALSE(embedded.IsValid(&why));
  SolverOptions options;
  set_method_options(options, embedded);
  EXPECT_EQ(options.method_options, std::vector<std::string>{"buffer_policy=motioncal"});
  const Recording data = record(scenario_doc(FitKind::kFull, 50.0, {{"pattern", "uniform"}, {"samples", 60}}));
  const SolverSummary<3> summary = find_solver("als").solve(data.raw, options);
  EXPECT_EQ(summary.status, SolverStatus::kInvalidInput);
  EXPECT_EQ(why, summary.message);
  embedded.buffer = 100;
  EXPECT_TRUE(embedded.IsValid(&why));
}

TEST(OptionsTyped, SolverOptionsIsValidGivesSolvesMessages) {
  SolverOptions options;
  std::string why;
  EXPECT_TRUE(options.IsValid(&why));
  const Recording data = record(scenario_doc(FitKind::kFull, 50.0, {{"pattern", "uniform"}, {"samples", 60}}));
  for (const double field : {-1.0, 0.0, 1e40, std::numeric_limits<double>::infinity()}) {
    options.field_norm = field;
    EXPECT_FALSE(options.IsValid(&why)) << field;
    const SolverSummary<3> summary = find_solver("sphere").solve(data.raw, options);
    EXPECT_EQ(summary.status, SolverStatus::kInvalidInput) << field;
    EXPECT_EQ(why, summary.message) << field;
  }
  options = {};
  options.data_units = "T";
  EXPECT_FALSE(options.IsValid(&why));
  EXPECT_EQ(why, "--units 'T': expected nT, uT, mG or G");
  options = {};
  options.tolerance = -1e-3;
  EXPECT_FALSE(options.IsValid(&why));
  EXPECT_EQ(why, "tolerance: '-0.001' is not allowed: expected a number in [0, 1]");
  options = {};
  options.max_iterations = 0;
  EXPECT_FALSE(options.IsValid(nullptr));
  options = {};
  options.degeneracy_ratio = 1.5;
  EXPECT_FALSE(options.IsValid(&why));
  EXPECT_EQ(why, "degeneracy_ratio: '1.5' is not allowed: expected a number in [0, 1]");
}

// The typed options give the strings' solve, bit for bit.
void expect_same_solve(const Solver& solver, const Samples<3>& samples, const SolverOptions& typed,
                       const SolverOptions& strings) {
  const SolverSummary<3> a = solver.solve(samples, typed);
  const SolverSummary<3> b = solver.solve(samples, strings);
  EXPECT_EQ(a.status, b.status) << solver.name() << ": " << a.message << " / " << b.message;
  EXPECT_EQ(a.message, b.message) << solver.name();
  EXPECT_EQ(a.iterations, b.iterations) << solver.name();
  EXPECT_EQ(a.calibration.compensation_matrix, b.calibration.compensation_matrix) << solver.name();
  EXPECT_EQ(a.calibration.offset, b.calibration.offset) << solver.name();
  EXPECT_EQ(a.calibration.field_norm, b.calibration.field_norm) << solver.name();
  EXPECT_EQ(a.refinement.has_value(), b.refinement.has_value()) << solver.name();
  if (a.refinement && b.refinement) {
    EXPECT_EQ(a.refinement->loss_scale, b.refinement->loss_scale) << solver.name();
    EXPECT_EQ(a.refinement->brief_report, b.refinement->brief_report) << solver.name();
  }
  EXPECT_EQ(a.uncertainty.has_value(), b.uncertainty.has_value()) << solver.name();
  EXPECT_EQ(a.diagnostics, b.diagnostics) << solver.name();
}

template <class T>
SolverOptions typed_solve_options(const T& typed, SolverOptions base = {}) {
  set_method_options(base, typed);
  return base;
}

TEST(OptionsTyped, TypedOptionsSolveAsTheStringsDo) {
  const Recording data = record(scenario_doc(FitKind::kFull, 50.0, {{"pattern", "uniform"}, {"samples", 300}}));
  SolverOptions strings;
  strings.field_norm = 50.0;
  SolverOptions base = strings;

  IterativeOptions iterative;
  iterative.window = IterativeOptions::Window::kStream;
  iterative.window_size = 40;
  iterative.max_iterations = 25;
  iterative.increment_tolerance = 1e-9;
  strings.method_options = {"window=stream", "window_size=40", "max_iterations=25", "tolerance=1e-9"};
  expect_same_solve(find_solver("iterative"), data.raw, typed_solve_options(iterative, base), strings);

  AlsOptions als;
  als.sigma = 0.1;
  strings.method_options = {"sigma=0.1"};
  expect_same_solve(find_solver("als"), data.raw, typed_solve_options(als, base), strings);

  EllipsoidOptions ellipsoid;
  ellipsoid.variant = EllipsoidOptions::Variant::kLi;
  ellipsoid.li_k = 5.5;
  ellipsoid.li_search = false;
  strings.method_options = {"variant=li", "li_k=5.5", "li_search=off"};
  expect_same_solve(find_solver("ellipsoid"), data.raw, typed_solve_options(ellipsoid, base), strings);

  TwoStepOptions twostep;
  twostep.sigma = 0.05;
  twostep.step_tolerance = 1e-7;
  twostep.max_iterations = 4;
  strings.method_options = {"sigma=0.05"};
  SolverOptions twostep_strings = strings;
  twostep_strings.tolerance = 1e-7;
  twostep_strings.max_iterations = 4;
  expect_same_solve(find_solver("twostep"), data.raw, typed_solve_options(twostep, base), twostep_strings);

  CeresOptions ceres;
  ceres.init = "ellipsoid";
  ceres.loss = RefinementOptions::Loss::kHuber;
  ceres.loss_scale = 0.2;
  ceres.residual = CeresOptions::Residual::kSquared;
  ceres.uncertainty = false;
  ceres.parameter_tolerance = 1e-8;
  ceres.max_iterations = 3;
  strings.method_options = {"init=ellipsoid", "loss=huber", "loss_scale=0.2", "residual=squared", "uncertainty=off"};
  SolverOptions ceres_strings = strings;
  ceres_strings.tolerance = 1e-8;
  ceres_strings.max_iterations = 3;
  expect_same_solve(find_solver("ceres"), data.raw, typed_solve_options(ceres, base), ceres_strings);

  MlOptions ml;
  ml.loss = RefinementOptions::Loss::kCauchy;
  ml.elimination = MlOptions::Elimination::kSchur;
  strings.method_options = {"loss=cauchy", "elimination=schur"};
  expect_same_solve(find_solver("ml"), data.raw, typed_solve_options(ml, base), strings);

  EmbeddedOptions embedded;
  embedded.precision = Precision::kFloat;
  embedded.buffer = 100;
  embedded.buffer_policy = EmbeddedOptions::BufferPolicy::kReservoir;
  strings.method_options = {"precision=float", "buffer=100", "buffer_policy=reservoir"};
  expect_same_solve(find_solver("als"), data.raw, typed_solve_options(embedded, base), strings);
}

// The firmware emulations, in their own units.
TEST(OptionsTyped, TypedFirmwareOptionsSolveAsTheStringsDo) {
  json doc = scenario_doc(FitKind::kFull, 500.0, {{"pattern", "uniform"}, {"samples", 1500}});
  doc["noise"] = {{"sigma", 1.0}};
  const Recording data = record(doc);
  SolverOptions strings;
  strings.data_units = "mG";
  strings.field_norm = 500.0;
  const SolverOptions base = strings;

  ArduPilotOptions ardupilot;
  ardupilot.fitness_mG = 20.5;
  ardupilot.offset_max_mG = 1500;
  ardupilot.retry = false;
  ardupilot.fix_radius = true;
  strings.method_options = {"fitness_mG=20.5", "offset_max_mG=1500", "retry=off", "fix_radius=on"};
  expect_same_solve(find_solver("ardupilot"), data.raw, typed_solve_options(ardupilot, base), strings);

  Px4Options px4;
  px4.initial_radius = 0.45;
  px4.sides = 4;
  px4.deadband = true;
  strings.method_options = {"initial_radius=0.45", "sides=4", "deadband=on"};
  expect_same_solve(find_solver("px4"), data.raw, typed_solve_options(px4, base), strings);

  MotionCalOptions motioncal;
  motioncal.counts = MotionCalOptions::Counts::kNearest;
  motioncal.display_every = 3;
  strings.method_options = {"counts=nearest", "display_every=3"};
  expect_same_solve(find_solver("motioncal"), data.raw, typed_solve_options(motioncal, base), strings);
}

}  // namespace
}  // namespace magbench
