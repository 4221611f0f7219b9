#include "cli/recordings_command.hpp"

#include <filesystem>

#include "magbench/compare/recordings.hpp"
#include "magbench/io/atomic_file.hpp"

namespace magbench::cli {
namespace {

std::string directory_of(const std::string& path) {
  const std::string dir = std::filesystem::path(path).parent_path().string();
  return dir.empty() ? "." : dir;
}

void write_outputs(const std::string& dir_name, const RecordingTrials& trials) {
  const std::vector<RecordingRow> rows = reduce_recording_trials(trials);
  const std::filesystem::path dir(dir_name);
  OutputSet outputs;
  outputs.add_directory(dir_name);
  outputs.add((dir / "results.csv").string(), recordings_csv(rows));
  outputs.add((dir / "results.json").string(), recordings_json(trials, rows).dump(2) + "\n");
  outputs.add((dir / "SUMMARY.md").string(), recordings_markdown(trials, rows));
  outputs.add((dir / "time.csv").string(), recordings_time_csv(rows));
  outputs.commit();
}

}  // namespace

int run_compare_recordings(const CompareArgs& args, const nlohmann::json& document, int shard, int shard_count) {
  const RecordingsExperiment experiment =
      recordings_experiment_from_json(document, args.experiment_path, directory_of(args.experiment_path));
  ComparisonOptions options;
  options.threads = args.threads;
  options.shard = shard;
  options.shard_count = shard_count;
  const RecordingTrials trials = run_recording_trials(experiment, options);
  if (!args.shard.empty()) {
    OutputSet outputs;
    outputs.add_directory(args.output_dir);
    outputs.add((std::filesystem::path(args.output_dir) / "trials.json").string(),
                recording_trials_to_json(trials).dump() + "\n");
    outputs.commit();
    return 0;
  }
  if (args.output_dir.empty()) {
    emit("", recordings_markdown(trials, reduce_recording_trials(trials)));
    return 0;
  }
  write_outputs(args.output_dir, trials);
  return 0;
}

int run_merge_recordings(const MergeArgs& args, const std::vector<nlohmann::json>& documents,
                         const std::vector<std::string>& sources) {
  std::vector<RecordingTrials> shards;
  for (std::size_t k = 0; k < documents.size(); ++k)
    shards.push_back(recording_trials_from_json(documents[k], sources[k]));
  write_outputs(args.output_dir, merge_recording_trials(shards, sources));
  return 0;
}

}  // namespace magbench::cli
