// What the shards of a recordings experiment exchange (compare --shard, merge): the items as JSON, read back
// with every record checked, and the shards of one run combined (compare/recordings.hpp).
#include <fmt/format.h>

#include <map>

#include "magbench/compare/recordings.hpp"
#include "magbench/models/types.hpp"

namespace magbench {

using nlohmann::json;

bool is_recording_trials(const json& document) { return document.is_object() && document.contains("recordings"); }

json recording_trials_to_json(const RecordingTrials& r) {
  return {{"experiment", r.experiment},
          {"description", r.description},
          {"recordings", r.recordings},
          {"has_accel", r.has_accel},
          {"solvers", r.solvers},
          {"folds", r.folds},
          {"digest", r.digest},
          {"shard", {r.shard, r.shard_count}},
          {"items", r.items}};
}

RecordingTrials recording_trials_from_json(const json& doc, const std::string& source) {
  try {
    RecordingTrials r;
    r.experiment = doc.at("experiment").get<std::string>();
    r.description = doc.at("description").get<std::string>();
    r.recordings = doc.at("recordings").get<std::vector<std::string>>();
    r.has_accel = doc.at("has_accel").get<std::vector<bool>>();
    r.solvers = doc.at("solvers").get<std::vector<std::string>>();
    r.folds = doc.at("folds").get<int>();
    r.digest = doc.at("digest").get<std::string>();
    r.shard = doc.at("shard").at(0).get<int>();
    r.shard_count = doc.at("shard").at(1).get<int>();
    r.items = doc.at("items").get<std::vector<json>>();
    if (r.shard_count < 1 || r.shard < 1 || r.shard > r.shard_count) throw std::invalid_argument("shard out of range");
    if (r.folds < 2 || r.has_accel.size() != r.recordings.size() ||
        r.items.size() != r.recordings.size() * static_cast<std::size_t>(r.folds)) {
      throw std::invalid_argument("item count");
    }
    // Every record as the reduction reads it, so that a malformed one is refused as the file's fault.
    for (const json& item : r.items) {
      if (item.is_null()) continue;
      const json& records = item.at("solvers");
      if (!records.is_array() || records.size() != r.solvers.size())
        throw std::invalid_argument("one record per solver expected");
      for (const json& record : records) {
        if (record.is_null()) continue;
        record.at("converged").get<bool>();
        record.at("iterations").get<int>();
        record.at("time_s").get<double>();
        if (record.at("converged").get<bool>()) record.at("spread").get<double>();
        if (!record.at("dip").is_null()) record.at("dip").get<double>();
      }
    }
    return r;
  } catch (const std::exception& e) {
    throw InputError(
        fmt::format("{}: not a trials file of `magbench compare --shard` over recordings ({})", source, e.what()));
  }
}

RecordingTrials merge_recording_trials(const std::vector<RecordingTrials>& shards,
                                       const std::vector<std::string>& sources) {
  if (shards.empty()) throw InputError("merge: no shard directories given");
  RecordingTrials merged = shards.front();
  std::map<int, std::string> source_of_shard;
  for (std::size_t k = 0; k < shards.size(); ++k) {
    const RecordingTrials& s = shards[k];
    if (s.digest != merged.digest || s.shard_count != merged.shard_count || s.items.size() != merged.items.size()) {
      throw InputError(
          fmt::format("{}: a shard of another run (digest {}, shard {}/{}) than {} (digest {}, {} shards): merge "
                      "the shards of one `compare --shard` run",
                      sources[k], s.digest, s.shard, s.shard_count, sources[0], merged.digest, merged.shard_count));
    }
    const auto [it, inserted] = source_of_shard.emplace(s.shard, sources[k]);
    if (!inserted)
      throw InputError(
          fmt::format("{}: shard {}/{} is given twice (also {})", sources[k], s.shard, s.shard_count, it->second));
    for (std::size_t i = 0; k > 0 && i < s.items.size(); ++i) {
      if (s.items[i].is_null()) continue;
      if (!merged.items[i].is_null())
        throw InputError(fmt::format("{}: item {} is also in another shard", sources[k], i));
      merged.items[i] = s.items[i];
    }
  }
  for (std::size_t i = 0; i < merged.items.size(); ++i) {
    if (merged.items[i].is_null()) {
      throw InputError(fmt::format("merge: fold {} of recording '{}' is in no shard: {} of {} shards given",
                                   i % static_cast<std::size_t>(merged.folds),
                                   merged.recordings[i / static_cast<std::size_t>(merged.folds)],
                                   source_of_shard.size(), merged.shard_count));
    }
  }
  merged.shard = 1;
  merged.shard_count = 1;
  return merged;
}

}  // namespace magbench
