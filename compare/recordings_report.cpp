// The reduction of a recordings experiment's items to (recording, solver) rows, the ranks on each recording
// and across them, and the output files (compare/recordings.hpp, docs/recordings.md).
#include <fmt/format.h>

#include <algorithm>
#include <cmath>
#include <limits>
#include <map>

#include "magbench/compare/recordings.hpp"
#include "magbench/models/statistics.hpp"
#include "magbench/models/types.hpp"

namespace magbench {
namespace {

using nlohmann::json;

std::string number(double value) { return fmt::format("{:.6g}", value); }

// The order on one recording: every solver that converged on all folds before any that failed on one, those
// by held-out spread, the failing ones by their number of failures and then spread.
bool ranks_before(const RecordingRow& a, const RecordingRow& b) {
  if ((a.failures > 0) != (b.failures > 0)) return a.failures == 0;
  if (a.failures != b.failures) return a.failures < b.failures;
  return a.heldout_spread < b.heldout_spread;
}

// Ranks 1..n on one recording; solvers the order cannot tell apart share the mean of their ranks.
void rank_recording(std::vector<RecordingRow*>& rows) {
  std::stable_sort(rows.begin(), rows.end(), [](const auto* a, const auto* b) { return ranks_before(*a, *b); });
  for (std::size_t first = 0; first < rows.size();) {
    std::size_t last = first + 1;
    while (last < rows.size() && !ranks_before(*rows[first], *rows[last])) ++last;
    for (std::size_t k = first; k < last; ++k) rows[k]->rank = 0.5 * static_cast<double>(first + 1 + last);
    first = last;
  }
  double best = std::numeric_limits<double>::infinity();
  for (const auto* r : rows) {
    if (r->failures == 0) best = std::min(best, r->heldout_spread);
  }
  for (auto* r : rows) r->ratio_to_best = r->failures == 0 && best > 0.0 ? r->heldout_spread / best : 0.0;
}

// A solver across the recordings: its median rank, its worst ratio to the best and where.
struct SolverStanding {
  std::string solver;
  double median_rank = 0.0;
  double worst_ratio = 0.0;  // infinity when it failed on a fold of some recording
  std::string worst_recording;
  int recordings = 0, failures = 0;  // recordings it ran on; folds it failed, summed
};

std::vector<SolverStanding> standings(const RecordingTrials& trials, const std::vector<RecordingRow>& rows) {
  std::vector<SolverStanding> out;
  for (const std::string& solver : trials.solvers) {
    SolverStanding s;
    s.solver = solver;
    std::vector<double> ranks;
    for (const auto& r : rows) {
      if (r.solver != solver) continue;
      ranks.push_back(r.rank);
      ++s.recordings;
      s.failures += r.failures;
      const double ratio = r.failures > 0 ? std::numeric_limits<double>::infinity() : r.ratio_to_best;
      if (s.worst_recording.empty() || ratio > s.worst_ratio) {
        s.worst_ratio = ratio;
        s.worst_recording = r.recording;
      }
    }
    if (s.recordings == 0) continue;  // no recording of its dimension
    s.median_rank = median(ranks);
    out.push_back(s);
  }
  std::stable_sort(out.begin(), out.end(), [](const auto& a, const auto& b) {
    return a.median_rank != b.median_rank ? a.median_rank < b.median_rank : a.worst_ratio < b.worst_ratio;
  });
  return out;
}

std::string ratio_text(double ratio) { return std::isinf(ratio) ? std::string("fails") : fmt::format("{:.3f}", ratio); }

}  // namespace

std::vector<RecordingRow> reduce_recording_trials(const RecordingTrials& trials) {
  const std::size_t folds = static_cast<std::size_t>(trials.folds);
  std::vector<RecordingRow> rows;
  for (std::size_t r = 0; r < trials.recordings.size(); ++r) {
    const std::size_t first_row = rows.size();
    for (std::size_t s = 0; s < trials.solvers.size(); ++s) {
      RecordingRow row;
      row.recording = trials.recordings[r];
      row.solver = trials.solvers[s];
      row.folds = trials.folds;
      std::vector<double> spreads, dips, iterations, times;
      bool applicable = true;
      for (std::size_t f = 0; f < folds; ++f) {
        const json& item = trials.items[r * folds + f];
        if (item.is_null())
          throw InputError(fmt::format("{}: fold {} of '{}' has not run", trials.experiment, f, row.recording));
        const json& record = item.at("solvers").at(s);
        if (record.is_null()) {
          applicable = false;
          break;
        }
        times.push_back(record.at("time_s").get<double>());
        if (!record.at("converged").get<bool>()) {
          ++row.failures;
          continue;
        }
        spreads.push_back(record.at("spread").get<double>());
        iterations.push_back(record.at("iterations").get<double>());
        if (!record.at("dip").is_null()) dips.push_back(record.at("dip").get<double>());
      }
      if (!applicable) continue;
      // Means in fold order: the same sum whatever ran where.
      double sum = 0.0;
      for (const double v : spreads) sum += v;
      row.heldout_spread = spreads.empty() ? 0.0 : sum / static_cast<double>(spreads.size());
      if (trials.has_accel[r] && !dips.empty()) {
        double dip_sum = 0.0;
        for (const double v : dips) dip_sum += v;
        row.dip_spread_deg = dip_sum / static_cast<double>(dips.size());
      }
      row.median_iterations = median(iterations);
      row.median_time_s = median(times);
      rows.push_back(row);
    }
    std::vector<RecordingRow*> on_recording;
    for (std::size_t k = first_row; k < rows.size(); ++k) on_recording.push_back(&rows[k]);
    rank_recording(on_recording);
  }
  return rows;
}

std::string recordings_csv(const std::vector<RecordingRow>& rows) {
  std::string out =
      "recording,solver,folds,failures,heldout_spread,dip_spread_deg,median_iterations,rank,ratio_to_best\n";
  for (const auto& r : rows) {
    // A solver that failed every fold has no spread: an empty field, not a perfect 0.
    const std::string spread = r.failures == r.folds ? std::string() : number(r.heldout_spread);
    out += fmt::format("{},{},{},{},{},{},{},{},{}\n", r.recording, r.solver, r.folds, r.failures, spread,
                       r.dip_spread_deg ? number(*r.dip_spread_deg) : std::string(), number(r.median_iterations),
                       number(r.rank), number(r.ratio_to_best));
  }
  return out;
}

std::string recordings_time_csv(const std::vector<RecordingRow>& rows) {
  std::string out = "recording,solver,median_time_s\n";
  for (const auto& r : rows) out += fmt::format("{},{},{}\n", r.recording, r.solver, number(r.median_time_s));
  return out;
}

json recordings_json(const RecordingTrials& trials, const std::vector<RecordingRow>& rows) {
  json list = json::array();
  for (const auto& r : rows) {
    list.push_back({{"recording", r.recording},
                    {"solver", r.solver},
                    {"folds", r.folds},
                    {"failures", r.failures},
                    {"heldout_spread", r.failures == r.folds ? json() : json(r.heldout_spread)},
                    {"dip_spread_deg", r.dip_spread_deg ? json(*r.dip_spread_deg) : json()},
                    {"median_iterations", r.median_iterations},
                    {"rank", r.rank},
                    {"ratio_to_best", r.ratio_to_best}});
  }
  json ranking = json::array();
  for (const auto& s : standings(trials, rows)) {
    ranking.push_back({{"solver", s.solver},
                       {"median_rank", s.median_rank},
                       {"worst_ratio", std::isinf(s.worst_ratio) ? json() : json(s.worst_ratio)},
                       {"worst_recording", s.worst_recording},
                       {"recordings", s.recordings},
                       {"failures", s.failures}});
  }
  return {{"experiment", trials.experiment},
          {"description", trials.description},
          {"folds", trials.folds},
          {"recordings", trials.recordings},
          {"rows", list},
          {"ranking", ranking}};
}

std::string recordings_markdown(const RecordingTrials& trials, const std::vector<RecordingRow>& rows) {
  std::string out = fmt::format("# {}\n\n{}\n\n", trials.experiment, trials.description);
  out += fmt::format(
      "Scored without a truth on {} recordings by {}-fold interleaved cross-validation (docs/recordings.md): each "
      "solver is fitted on the other folds, and `held-out spread` is the standard deviation over the mean of the "
      "corrected magnitude on the held-out fold, averaged over the folds. A solver that fails on any fold ranks "
      "below every one that does not; ties share their mean rank.\n\n",
      trials.recordings.size(), trials.folds);
  out +=
      "## Ranking across the recordings\n\n| solver | median rank | worst ratio to the best | on | failed folds |\n"
      "|---|---|---|---|---|\n";
  for (const auto& s : standings(trials, rows)) {
    out += fmt::format("| {} | {:g} | {} | {} | {} of {} |\n", s.solver, s.median_rank, ratio_text(s.worst_ratio),
                       s.worst_recording, s.failures, s.recordings * trials.folds);
  }
  const auto per_recording = [&](const std::string& title, bool dip) {
    std::string text = fmt::format(
        "\n## {}\n\n| recording | solver | failures | {} | rank | ratio to the best |\n"
        "|---|---|---|---|---|---|\n",
        title, dip ? "held-out dip spread (deg)" : "held-out spread (%)");
    for (const auto& r : rows) {
      if (dip && !r.dip_spread_deg) continue;
      const std::string value = r.failures == r.folds ? std::string("-")
                                : dip                 ? fmt::format("{:.4g}", *r.dip_spread_deg)
                                                      : fmt::format("{:.4g}", 100.0 * r.heldout_spread);
      text += fmt::format("| {} | {} | {} of {} | {} | {:g} | {} |\n", r.recording, r.solver, r.failures, r.folds,
                          value, r.rank, r.failures > 0 ? std::string("fails") : ratio_text(r.ratio_to_best));
    }
    return text;
  };
  out += per_recording("Held-out spread of the corrected magnitude", false);
  if (std::any_of(rows.begin(), rows.end(), [](const auto& r) { return r.dip_spread_deg.has_value(); })) {
    out += per_recording("Held-out spread of the dip (recordings with an accelerometer; rank and ratio by magnitude)",
                         true);
  }
  return out;
}

}  // namespace magbench
