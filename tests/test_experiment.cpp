// The Monte-Carlo comparison runner (compare/experiment.cpp): deterministic whatever the thread count,
// exact on noise-free data, ratios to the Cramer-Rao bound near 1 for efficient solvers, and clear refusals
// of bad experiments.
#include <fmt/format.h>
#include <gtest/gtest.h>

#include <algorithm>
#include <numeric>

#include "magbench/compare/experiment.hpp"
#include "magbench/models/cramer_rao.hpp"
#include "magbench/simulate/simulator.hpp"
#include "magbench/models/types.hpp"
#include "test_support.hpp"

namespace magbench {
namespace {

using nlohmann::json;
using testing::experiment_doc;

TEST(Experiment, TheSameBytesWhateverTheThreadCount) {
  const Experiment e = experiment_from_json(experiment_doc(0.5, 6), "test.json", ".");
  const auto one = run_comparison(e, {0, 1, 1, 1, {}});
  const auto two = run_comparison(e, {0, 2, 1, 1, {}});
  const auto four = run_comparison(e, {0, 4, 1, 1, {}});
  EXPECT_EQ(comparison_csv(one), comparison_csv(two));
  EXPECT_EQ(comparison_csv(one), comparison_csv(four));
  EXPECT_EQ(comparison_json(e.name, e.description, one).dump(), comparison_json(e.name, e.description, four).dump());
  EXPECT_EQ(comparison_markdown(e.name, e.description, one), comparison_markdown(e.name, e.description, two));
  // One row per cell and solver, cells in grid order.
  EXPECT_EQ(one.size(), 2 * e.solvers.size());
  EXPECT_EQ(one.front().cell.front().second, "uniform");
  EXPECT_EQ(one.back().cell.front().second, "cap");
}

// run_trials reports its progress through the callback, once per trial, ending at the total, and prints
// nothing itself (the CLI prints the progress).
TEST(Experiment, ReportsProgressThroughTheCallbackAndPrintsNothing) {
  const Experiment e = experiment_from_json(experiment_doc(0.5, 3), "test.json", ".");
  std::vector<std::size_t> finished;
  std::size_t total = 0;
  ComparisonOptions options;
  options.threads = 2;
  options.progress = [&](const TrialProgress& p) {
    EXPECT_EQ(p.experiment, e.name);
    EXPECT_GE(p.elapsed_s, 0.0);
    finished.push_back(p.finished);
    total = p.total;
  };
  ::testing::internal::CaptureStderr();
  const TrialResults trials = run_trials(e, options);
  EXPECT_EQ(::testing::internal::GetCapturedStderr(), "");
  EXPECT_EQ(total, trials.items.size());  // one item per (cell, trial): 2 cells x 3 trials
  std::sort(finished.begin(), finished.end());
  std::vector<std::size_t> expected(total);
  std::iota(expected.begin(), expected.end(), std::size_t{1});
  EXPECT_EQ(finished, expected);
}

// Shards run disjoint slices of the trials; merged, they give the unsharded bytes. Through the program too.
TEST(Experiment, ShardsMergeIntoTheUnshardedBytes) {
  const Experiment e = experiment_from_json(experiment_doc(0.5, 5), "test.json", ".");
  const auto whole = run_comparison(e, {0, 2, 1, 1, {}});
  std::vector<TrialResults> shards;
  for (int i = 1; i <= 3; ++i)
    shards.push_back(trials_from_json(json::parse(trials_to_json(run_trials(e, {0, 1, i, 3, {}})).dump()), "shard"));
  const auto merged = reduce_trials(merge_trials(shards, {"a", "b", "c"}));
  EXPECT_EQ(comparison_csv(merged), comparison_csv(whole));
  // Timings differ between runs: the same (cell, solver) rows, each with a measured time.
  for (const auto& [m, w] : {std::pair{merged, whole}}) {
    ASSERT_EQ(m.size(), w.size());
    for (std::size_t i = 0; i < m.size(); ++i) {
      EXPECT_EQ(m[i].cell, w[i].cell);
      EXPECT_EQ(m[i].solver, w[i].solver);
      EXPECT_GT(m[i].median_time_s, 0.0) << m[i].solver;
    }
  }
  EXPECT_THROW(merge_trials({shards[0], shards[2]}, {"a", "c"}), InputError);  // shard 2 of 3 missing
  EXPECT_THROW(merge_trials({shards[0], shards[0], shards[1], shards[2]}, {"a", "a", "b", "c"}), InputError);

  testing::ScratchDir dir;
  const std::string experiment = std::string(MAGBENCH_SOURCE_DIR) + "/bench/experiments/regression.json";
  ASSERT_EQ(
      testing::run_magbench(dir, fmt::format("compare '{}' --trials 3 -o '{}'", experiment, (dir / "whole").string()))
          .exit_code,
      0);
  for (const char* shard : {"1/2", "2/2"}) {
    const auto r = testing::run_magbench(dir, fmt::format("compare '{}' --trials 3 --shard {} -o '{}'", experiment,
                                                          shard, (dir / (std::string("s") + shard[0])).string()));
    ASSERT_EQ(r.exit_code, 0) << r.err;
  }
  const auto merge = testing::run_magbench(dir, fmt::format("merge '{}' '{}' -o '{}'", (dir / "s1").string(),
                                                            (dir / "s2").string(), (dir / "merged").string()));
  ASSERT_EQ(merge.exit_code, 0) << merge.err;
  for (const char* file : {"results.csv", "results.json", "SUMMARY.md"}) {
    EXPECT_EQ(testing::read_text(dir / "merged" / file), testing::read_text(dir / "whole" / file)) << file;
  }
  const auto partial =
      testing::run_magbench(dir, fmt::format("merge '{}' -o '{}'", (dir / "s1").string(), (dir / "m2").string()));
  EXPECT_EQ(partial.exit_code, 2);
  EXPECT_NE(partial.err.find("missing"), std::string::npos) << partial.err;
}

TEST(Experiment, NoiseFreeDataAreRecoveredAndHaveNoBound) {
  const Experiment e = experiment_from_json(experiment_doc(0.0, 3), "test.json", ".");
  const auto rows = run_comparison(e, {});
  ASSERT_EQ(rows.size(), 2 * e.solvers.size());
  for (const ComparisonRow& row : rows) {
    EXPECT_EQ(row.failures, 0) << row.solver;
    EXPECT_EQ(row.offset_over_bound, 0.0) << "no noise, no bound";
    if (row.solver == "sphere") {
      EXPECT_GT(row.shape_rms, 0.05) << "the sphere fits no gains";
    } else {
      EXPECT_LT(row.offset_rms, 1e-8) << row.solver;
      EXPECT_LT(row.shape_rms, 1e-9) << row.solver;
    }
  }
}

// The bound ratios come out near 1 for the solvers the tests show efficient (100 trials: about +-7 %).
TEST(Experiment, BoundRatiosOfEfficientSolversAreNearOne) {
  json doc = experiment_doc(0.05, 100);
  doc["grid"] = json::array();
  doc["solvers"] = {{{"method", "ceres"}}, {{"method", "ml"}}, {{"method", "als"}}};
  const Experiment e = experiment_from_json(doc, "test.json", ".");
  const auto rows = run_comparison(e, {});
  ASSERT_EQ(rows.size(), 3u);
  for (const ComparisonRow& row : rows) {
    EXPECT_NEAR(row.offset_over_bound, 1.0, 0.15) << row.solver;
    EXPECT_NEAR(row.shape_over_bound, 1.0, 0.15) << row.solver;
    EXPECT_NEAR(row.magnitude_over_bound, 1.0, 0.15) << row.solver;
    EXPECT_LE(row.offset_rms, row.offset_p95 * 1.5);
  }
}

// With gross outliers every row also has its ratios to the bound of each trial's inliers alone, computed here
// from the same simulated trials; the columns come after every other one, and only where there are outliers.
TEST(Experiment, OutliersAddTheRatiosToTheInliersBound) {
  json doc = experiment_doc(0.25, 3);
  doc["scenario"]["sampling"]["samples"] = 300;
  doc["grid"] = {{{"path", "noise.outlier_fraction"}, {"values", {0.0, 0.2}}}};
  doc["solvers"] = {{{"method", "als"}}};
  doc["seed"] = 40;
  const Experiment e = experiment_from_json(doc, "test.json", ".");
  const auto rows = run_comparison(e, {0, 2, 1, 1, {}});
  ASSERT_EQ(rows.size(), 2u);
  double all_sq = 0.0, inlier_sq = 0.0;
  for (int t = 0; t < 3; ++t) {
    json scenario = doc["scenario"];
    scenario["noise"]["outlier_fraction"] = 0.2;
    scenario["seed"] = 40 + t;
    const Recording rec = simulate(scenario_from_json(scenario, "test"));
    ASSERT_EQ(rec.outlier_indices.size(), 60u);
    const Samples<3> noise_free = rec.truth.noise_free_readings(rec.body_field);
    Samples<3> inliers(3, 240);
    Eigen::Index k = 0;
    for (Eigen::Index i = 0; i < 300; ++i) {
      if (std::find(rec.outlier_indices.begin(), rec.outlier_indices.end(), static_cast<int>(i)) ==
          rec.outlier_indices.end())
        inliers.col(k++) = noise_free.col(i);
    }
    ASSERT_EQ(k, 240);
    all_sq += std::pow(cramer_rao_bound(rec.truth.calibration(), noise_free, 0.25).offset_rms, 2);
    inlier_sq += std::pow(cramer_rao_bound(rec.truth.calibration(), inliers, 0.25).offset_rms, 2);
  }
  const ComparisonRow& clean = rows[0];
  const ComparisonRow& dirty = rows[1];
  EXPECT_TRUE(clean.inlier_bound && dirty.inlier_bound);
  EXPECT_EQ(clean.offset_over_inlier_bound, clean.offset_over_bound) << "no outliers: every sample is an inlier";
  EXPECT_EQ(clean.shape_over_inlier_bound, clean.shape_over_bound);
  ASSERT_EQ(dirty.failures, 0);
  EXPECT_NEAR(dirty.offset_over_bound, dirty.offset_rms / std::sqrt(all_sq / 3.0), 1e-12 * dirty.offset_over_bound);
  EXPECT_NEAR(dirty.offset_over_inlier_bound, dirty.offset_rms / std::sqrt(inlier_sq / 3.0),
              1e-12 * dirty.offset_over_inlier_bound);
  EXPECT_LT(dirty.offset_over_inlier_bound, dirty.offset_over_bound) << "fewer samples, a larger bound";
  EXPECT_LT(dirty.shape_over_inlier_bound, dirty.shape_over_bound);
  EXPECT_LT(dirty.magnitude_over_inlier_bound, dirty.magnitude_over_bound);
  // The columns: after every other one, in the CSV, the JSON and the table.
  const std::string csv = comparison_csv(rows);
  const std::string header = csv.substr(0, csv.find('\n'));
  EXPECT_TRUE(
      header.ends_with(",residual_rms,offset_over_inlier_bound,shape_over_inlier_bound,"
                       "magnitude_over_inlier_bound"))
      << header;
  EXPECT_TRUE(comparison_json(e.name, e.description, rows)["rows"][1].contains("offset_over_inlier_bound"));
  EXPECT_NE(comparison_markdown(e.name, e.description, rows).find("| offset / inlier bound |"), std::string::npos);
  // The trials file round-trips it (shards), and an experiment without outliers has no such columns.
  const TrialResults trials = run_trials(e, {0, 1, 1, 1, {}});
  EXPECT_EQ(comparison_csv(reduce_trials(trials_from_json(json::parse(trials_to_json(trials).dump()), "t"))), csv);
  doc["grid"] = {{{"path", "noise.outlier_fraction"}, {"values", {0.0}}}};
  const auto plain = run_comparison(experiment_from_json(doc, "test.json", "."), {0, 2, 1, 1, {}});
  EXPECT_FALSE(plain[0].inlier_bound);
  EXPECT_EQ(comparison_csv(plain).find("inlier"), std::string::npos);
  EXPECT_EQ(comparison_markdown(e.name, e.description, plain).find("inlier"), std::string::npos);
}

TEST(Experiment, BadExperimentsAreRefusedWithTheReason) {
  const auto refusal = [](const json& doc) {
    try {
      experiment_from_json(doc, "exp.json", ".");
    } catch (const InputError& e) {
      return std::string(e.what());
    }
    return std::string("accepted");
  };
  json doc = experiment_doc(0.1, 2);
  doc["trails"] = 3;
  EXPECT_NE(refusal(doc).find("\"trails\""), std::string::npos) << refusal(doc);
  doc = experiment_doc(0.1, 2);
  doc["solvers"] = {{{"method", "magic"}}};
  EXPECT_NE(refusal(doc).find("magic"), std::string::npos) << refusal(doc);
  doc["solvers"] = {{{"method", "ceres"}, {"options", {"loss=median"}}}};
  EXPECT_NE(refusal(doc).find("loss"), std::string::npos) << refusal(doc);
  doc = experiment_doc(0.1, 2);
  doc["grid"] = {{{"path", "sampling.patern"}, {"values", {"cap"}}}};
  EXPECT_NE(refusal(doc).find("patern"), std::string::npos) << refusal(doc);
  doc["grid"] = {{{"path", "noise.sigma"}}};
  EXPECT_NE(refusal(doc).find("grid"), std::string::npos) << refusal(doc);
  doc = experiment_doc(0.1, 2);
  doc.erase("scenario");
  EXPECT_NE(refusal(doc).find("scenario"), std::string::npos) << refusal(doc);
}

}  // namespace
}  // namespace magbench
