/* MagBench calibration (method ellipsoid, 300 samples of raw.csv).
 * corrected = magbench_compensation_matrix * (raw - magbench_hard_iron_offset), in the units of the data;
 * |corrected| = magbench_field_norm for a perfect sample. */
#ifndef MAGBENCH_CALIBRATION_H
#define MAGBENCH_CALIBRATION_H

static const double magbench_hard_iron_offset[3] = {14.163272247936336, -7.873316360484184, 20.732346972213033};
static const double magbench_compensation_matrix[3][3] = {
    {0.9223620004538433, -0.02300686916923729, 0.0020488632555786057},
    {-0.02300686916923729, 1.1019788002178714, -0.006325435881581375},
    {0.002048863255578605, -0.006325435881581378, 0.9843949079373285}};
static const double magbench_field_norm = 51.227970308990805;

#endif
