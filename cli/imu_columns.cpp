#include "cli/imu_columns.hpp"

#include <fmt/format.h>
#include <fmt/ranges.h>

#include <algorithm>
#include <fstream>
#include <sstream>

namespace magbench::cli {
namespace {

bool is_number(const std::string& text) {
  return !text.empty() && std::all_of(text.begin(), text.end(), [](char c) { return c >= '0' && c <= '9'; }) &&
         text.find_first_not_of('0') != std::string::npos;
}

// The fields of the first lines of a file (comma or whitespace separated), to look for a header naming the
// accelerometer's columns. Only the first 64 KiB are read: a header is near the top.
std::vector<std::vector<std::string>> leading_lines(const std::string& path) {
  std::ifstream in(path, std::ios::binary);
  std::string text(64 * 1024, '\0');
  in.read(text.data(), static_cast<std::streamsize>(text.size()));
  text.resize(static_cast<std::size_t>(in.gcount()));
  std::vector<std::vector<std::string>> lines;
  std::istringstream stream(text);
  std::string line;
  while (std::getline(stream, line)) {
    std::replace(line.begin(), line.end(), ',', ' ');
    std::replace(line.begin(), line.end(), '\t', ' ');
    std::replace(line.begin(), line.end(), '\r', ' ');
    std::istringstream fields(line);
    std::vector<std::string> names;
    for (std::string f; fields >> f;) names.push_back(f);
    lines.push_back(std::move(names));
  }
  return lines;
}

// ax,ay,az or acc_x,acc_y,acc_z when one header line names all three (and gx,gy,gz / gyr_x.. likewise).
std::vector<std::string> detect(const std::vector<std::vector<std::string>>& lines,
                                const std::vector<std::vector<std::string>>& candidates) {
  for (const auto& names : lines) {
    for (const auto& candidate : candidates) {
      if (std::all_of(candidate.begin(), candidate.end(),
                      [&](const std::string& c) { return std::find(names.begin(), names.end(), c) != names.end(); })) {
        return candidate;
      }
    }
  }
  return {};
}

void check_count(const std::vector<std::string>& columns, const char* flag, std::size_t count) {
  if (!columns.empty() && columns.size() != count) {
    throw InputError(fmt::format("{} {}: expected {} column{} (names or numbers from 1)", flag, fmt::join(columns, ","),
                                 count, count == 1 ? "" : "s"));
  }
}

}  // namespace

SampleTable read_calibration_recording(const CalibrateArgs& args, std::optional<ImuData>& imu) {
  const RecordingArgs& rec = args.recording;
  const bool wants_imu = !args.accel_columns.empty() || !args.gyro_columns.empty() || !args.time_column.empty();
  if (!args.accel_columns.empty() && args.no_accel) throw InputError("--accel and --no-accel contradict each other");
  if (args.planar && wants_imu) throw InputError("--accel, --gyro and --time need a 3-D calibration (drop --planar)");
  if ((!args.gyro_columns.empty() || !args.time_column.empty()) && args.accel_columns.empty() && args.no_accel) {
    throw InputError("--gyro and --time are used with the accelerometer: drop --no-accel");
  }
  check_count(args.accel_columns, "--accel", 3);
  check_count(args.gyro_columns, "--gyro", 3);
  if (args.planar) return read_recording(rec, 2);

  ImuData data;
  data.accel_columns = args.accel_columns;
  data.gyro_columns = args.gyro_columns;
  data.time_column = args.time_column;
  const bool named = rec.columns.empty() || !is_number(rec.columns.front());
  if (data.accel_columns.empty() && !args.no_accel && named && rec.input_path != "-") {
    const auto lines = leading_lines(rec.input_path);
    data.accel_columns = detect(lines, {{"ax", "ay", "az"}, {"acc_x", "acc_y", "acc_z"}});
    data.accel_detected = !data.accel_columns.empty();
  }
  if (data.accel_columns.empty()) {
    if (wants_imu) throw InputError("--gyro and --time need the accelerometer's columns: give them with --accel");
    return read_recording(rec, 3);
  }

  // One read of every column, so the rows stay together; the names of each flag in messages.
  std::vector<std::pair<std::string, std::string>> requested;  // column, flag
  const std::vector<std::string> plain = {"x", "y", "z"}, prefixed = {"mx", "my", "mz"};
  for (const auto& c : rec.columns.empty() ? plain : rec.columns) requested.emplace_back(c, "--columns");
  for (const auto& c : data.accel_columns) requested.emplace_back(c, "--accel");
  for (const auto& c : data.gyro_columns) requested.emplace_back(c, "--gyro");
  if (!data.time_column.empty()) requested.emplace_back(data.time_column, "--time");
  for (std::size_t i = 0; i < requested.size(); ++i) {
    if (is_number(requested[i].first) == named) {
      throw InputError(
          fmt::format("{} {}: give every column (magnetometer, accelerometer, gyroscope, time) by name, or "
                      "every one by number from 1",
                      requested[i].second, requested[i].first));
    }
    for (std::size_t j = 0; j < i; ++j) {
      // The default magnetometer columns are x,y,z or mx,my,mz: neither may be read twice.
      const bool default_alternative = rec.columns.empty() && j < 3 && requested[i].first == prefixed[j];
      if (requested[j].first == requested[i].first || default_alternative) {
        throw InputError(fmt::format("{} {}: column '{}' is already read by {}: name each column once",
                                     requested[i].second, requested[i].first, requested[i].first, requested[j].second));
      }
    }
  }
  ReadOptions options;
  options.scale = 1.0;  // --scale applies to the magnetometer only (below)
  options.collapse_repeats = !rec.keep_repeats;
  for (const auto& [c, flag] : requested) options.columns.push_back(c);
  if (rec.columns.empty()) {
    options.alternative_columns = options.columns;
    std::copy(prefixed.begin(), prefixed.end(), options.alternative_columns.begin());
  }
  SampleTable table = read_samples(rec.input_path, options);
  const Eigen::Index n = table.values.cols();
  data.accel = table.values.middleRows(3, 3);
  Eigen::Index next = 6;
  if (!data.gyro_columns.empty()) {
    data.gyro = Samples<3>(table.values.middleRows(next, 3) * (args.gyro_units == "deg/s" ? deg_to_rad(1.0) : 1.0));
    next += 3;
  }
  if (!data.time_column.empty()) {
    std::vector<double> t(static_cast<std::size_t>(n));
    for (Eigen::Index k = 0; k < n; ++k) t[static_cast<std::size_t>(k)] = table.values(next, k);
    for (std::size_t k = 1; k < t.size(); ++k) {
      if (!(t[k] > t[k - 1])) {
        throw InputError(fmt::format("{}: --time {}: data row {} has time {} after {}: the time column must increase",
                                     rec.input_path == "-" ? kStandardInputName : rec.input_path, data.time_column,
                                     k + 1, t[k], t[k - 1]));
      }
    }
    data.time_s = std::move(t);
  }
  // The magnetometer's table as read_recording gives it: its three columns, scaled.
  SampleTable mag = std::move(table);
  mag.values = Eigen::MatrixXd(mag.values.topRows(3) * rec.scale);
  mag.columns.resize(3);
  imu = std::move(data);
  return mag;
}

void add_alignment_json(nlohmann::json& out, const AlignmentSummary& s, const ImuData& imu,
                        const AlignmentOptions& options) {
  const auto matrix = [](const Matrix3& m) {
    nlohmann::json rows = nlohmann::json::array();
    for (int r = 0; r < 3; ++r) rows.push_back({m(r, 0), m(r, 1), m(r, 2)});
    return rows;
  };
  const Vector3 start = roll_pitch_yaw_deg(s.start_alignment);
  out["frame"] = "accelerometer";
  out["alignment"] = {
      {"matrix", matrix(s.alignment)},
      {"roll_deg", s.roll_pitch_yaw_deg(0)},
      {"pitch_deg", s.roll_pitch_yaw_deg(1)},
      {"yaw_deg", s.roll_pitch_yaw_deg(2)},
      {"sigma_deg", {{"roll", s.sigma_deg(0)}, {"pitch", s.sigma_deg(1)}, {"yaw", s.sigma_deg(2)}}},
      {"rotation_sigma_deg", {s.rotation_sigma_deg(0), s.rotation_sigma_deg(1), s.rotation_sigma_deg(2)}},
      {"closed_form",
       {{"roll_deg", start(0)},
        {"pitch_deg", start(1)},
        {"yaw_deg", start(2)},
        {"inclination_deg", s.start_inclination_deg}}},
      {"magnitude_sigma", s.magnitude_sigma},
      {"dot_sigma", s.dot_sigma},
      {"dip_spread_deg", s.dip_spread_deg},
      {"ceres", s.ceres_report},
      {"accel_columns", imu.accel_columns},
      {"accel_columns_detected", imu.accel_detected},
  };
  if (imu.gyro) out["alignment"]["gyro_columns"] = imu.gyro_columns;
  if (imu.time_s && imu.time_s->size() > 1) {
    out["alignment"]["sample_rate_hz"] =
        static_cast<double>(imu.time_s->size() - 1) / (imu.time_s->back() - imu.time_s->front());
  }
  out["inclination_deg"] = s.inclination_deg;
  out["inclination_sigma_deg"] = s.inclination_sigma_deg;
  nlohmann::json samples = {{"used", s.samples_used},
                            {"dropped_accelerating", s.dropped_accel},
                            {"dropped_turning", s.dropped_gyro},
                            {"accel_tolerance", options.accel_tolerance}};
  if (imu.gyro) samples["max_rate_rad_s"] = options.max_rate_rad_s;
  out["alignment_samples"] = samples;
}

}  // namespace magbench::cli
