// Reimplemented from PaulStoffregen/MotionCal @c24740cd8f8a2ccd5f8aa06be8965ff52b7ee920, magcal.c and matrix.c
// (see motioncal_magcal.hpp). Where the C source calls fabs on a float the argument is promoted to double and
// the arithmetic that follows is double until the assignment to float; the code below spells those
// promotions out (to_double) so that the roundings are C's.
#include "magbench/solvers/motioncal_magcal.hpp"

#include <cmath>

namespace magbench::motioncal {
namespace {

constexpr float kDefaultB = 50.0F;         // DEFAULTB, magcal.c
constexpr float kOneThird = 0.33333333F;   // ONETHIRD
constexpr float kOneSixth = 0.166666667F;  // ONESIXTH
constexpr int kJacobiSweeps = 15;          // NITERATIONS, matrix.c eigencompute

// C's fabs(float): double.
double cfabs(float x) { return std::fabs(static_cast<double>(x)); }

void set_identity(float A[][3]) {  // f3x3matrixAeqI
  for (int i = 0; i < 3; i++) {
    for (int j = 0; j < 3; j++) A[i][j] = 0.0F;
    A[i][i] = 1.0F;
  }
}

void scale_3x3(float A[][3], float scalar) {  // f3x3matrixAeqAxScalar
  for (int i = 0; i < 3; i++)
    for (int j = 0; j < 3; j++) A[i][j] *= scalar;
}

void negate_3x3(float A[][3]) {  // f3x3matrixAeqMinusA
  for (int i = 0; i < 3; i++)
    for (int j = 0; j < 3; j++) A[i][j] = -A[i][j];
}

// f3x3matrixAeqInvSymB: only the on and above diagonal terms of B are read; identity when singular.
void invert_symmetric_3x3(float A[][3], float B[][3]) {
  const float b11b22 = B[1][1] * B[2][2] - B[1][2] * B[1][2];
  const float b12b02 = B[1][2] * B[0][2] - B[0][1] * B[2][2];
  const float b01b12 = B[0][1] * B[1][2] - B[1][1] * B[0][2];
  float det = B[0][0] * b11b22 + B[0][1] * b12b02 + B[0][2] * b01b12;
  if (det != 0.0F) {
    det = 1.0F / det;
    A[0][0] = b11b22 * det;
    A[1][0] = A[0][1] = b12b02 * det;
    A[2][0] = A[0][2] = b01b12 * det;
    A[1][1] = (B[0][0] * B[2][2] - B[0][2] * B[0][2]) * det;
    A[2][1] = A[1][2] = (B[0][2] * B[0][1] - B[0][0] * B[1][2]) * det;
    A[2][2] = (B[0][0] * B[1][1] - B[0][1] * B[0][1]) * det;
  } else {
    set_identity(A);
  }
}

float determinant_3x3(float A[][3]) {  // f3x3matrixDetA
  return (A[0][0] * (A[1][1] * A[2][2] - A[1][2] * A[2][1]) + A[0][1] * (A[1][2] * A[2][0] - A[1][0] * A[2][2]) +
          A[0][2] * (A[1][0] * A[2][1] - A[1][1] * A[2][0]));
}

void identity_rows(float A[][10], int n) {  // fmatrixAeqI on the rows of A
  for (int i = 0; i < n; i++) {
    for (int j = 0; j < n; j++) A[i][j] = 0.0F;
    A[i][i] = 1.0F;
  }
}

// fmatrixAeqInvA: Gauss-Jordan with full pivoting, in place; the identity when singular.
void invert_in_place(float A[][10], int isize) {
  int iColInd[10], iRowInd[10], iPivot[10];
  int iPivotRow = 0, iPivotCol = 0;
  for (int j = 0; j < isize; j++) iPivot[j] = 0;
  for (int i = 0; i < isize; i++) {
    float largest = 0.0F;
    for (int j = 0; j < isize; j++) {
      if (iPivot[j] != 1) {
        for (int k = 0; k < isize; k++) {
          if (iPivot[k] == 0) {
            if (cfabs(A[j][k]) >= largest) {
              iPivotRow = j;
              iPivotCol = k;
              largest = static_cast<float>(cfabs(A[iPivotRow][iPivotCol]));
            }
          } else if (iPivot[k] > 1) {
            identity_rows(A, isize);
            return;
          }
        }
      }
    }
    iPivot[iPivotCol]++;
    if (iPivotRow != iPivotCol) {
      for (int l = 0; l < isize; l++) {
        const float t = A[iPivotRow][l];
        A[iPivotRow][l] = A[iPivotCol][l];
        A[iPivotCol][l] = t;
      }
    }
    iRowInd[i] = iPivotRow;
    iColInd[i] = iPivotCol;
    if (A[iPivotCol][iPivotCol] == 0.0F) {
      identity_rows(A, isize);
      return;
    }
    const float recippiv = 1.0F / A[iPivotCol][iPivotCol];
    A[iPivotCol][iPivotCol] = 1.0F;
    for (int l = 0; l < isize; l++) A[iPivotCol][l] *= recippiv;
    for (int m = 0; m < isize; m++) {
      if (m != iPivotCol) {
        const float scaling = A[m][iPivotCol];
        A[m][iPivotCol] = 0.0F;
        for (int l = 0; l < isize; l++) A[m][l] -= A[iPivotCol][l] * scaling;
      }
    }
  }
  for (int l = isize - 1; l >= 0; l--) {
    const int i = iRowInd[l], j = iColInd[l];
    if (i != j) {
      for (int k = 0; k < isize; k++) {
        const float t = A[k][i];
        A[k][i] = A[k][j];
        A[k][j] = t;
      }
    }
  }
}

// Offset of the first valid slot, in counts: the solvers subtract it before scaling (magcal.c iOffset).
// Returns the number of valid slots; calls f(slot) for each in slot order.
template <typename F>
int for_each_valid(const MagCalibration& cal, std::int16_t offset[3], F&& f) {
  int count = 0;
  for (int j = 0; j < cal.capacity(); j++) {
    if (!cal.valid[j]) continue;
    if (count == 0) {
      for (int k = 0; k < 3; k++) offset[k] = cal.BpFast[j][k];
    }
    f(j);
    count++;
  }
  return count;
}

}  // namespace

MagCalibration::MagCalibration(int capacity)
    : BpFast(static_cast<std::size_t>(capacity), std::array<std::int16_t, 3>{0, 0, 0}),
      valid(static_cast<std::size_t>(capacity), 0) {}

int MagCalibration::count() const {
  int n = 0;
  for (const std::int8_t v : valid) n += v ? 1 : 0;
  return n;
}

void reset(MagCalibration& cal) {
  MagCalibration fresh(cal.capacity());
  fresh.V[2] = 80.0F;  // rawdata.c: "initial guess"
  fresh.invW[0][0] = fresh.invW[1][1] = fresh.invW[2][2] = 1.0F;
  fresh.FitError = 100.0F;
  fresh.FitErrorAge = 100.0F;
  fresh.B = 50.0F;
  cal = std::move(fresh);
}

void eigencompute(float A[][10], float eigval[], float eigvec[][10], int n) {
  for (int ir = 0; ir < n; ir++) {
    for (int ic = 0; ic < n; ic++) eigvec[ir][ic] = 0.0F;
    eigvec[ir][ir] = 1.0F;
    eigval[ir] = A[ir][ir];
  }
  int ctr = 0;
  float residue;
  do {
    residue = 0.0F;
    for (int ir = 0; ir < n - 1; ir++) {
      for (int ic = ir + 1; ic < n; ic++) residue = static_cast<float>(residue + cfabs(A[ir][ic]));
    }
    if (residue > 0.0F) {
      for (int ir = 0; ir < n - 1; ir++) {
        for (int ic = ir + 1; ic < n; ic++) {
          if (cfabs(A[ir][ic]) > 0.0F) {
            const float cot2phi = 0.5F * (eigval[ic] - eigval[ir]) / (A[ir][ic]);
            float tanphi = static_cast<float>(1.0F / (cfabs(cot2phi) + std::sqrt(1.0F + cot2phi * cot2phi)));
            if (cot2phi < 0.0F) tanphi = -tanphi;
            const float cosphi = 1.0F / std::sqrt(1.0F + tanphi * tanphi);
            const float sinphi = tanphi * cosphi;
            const float tanhalfphi = sinphi / (1.0F + cosphi);
            float ftmp = tanphi * A[ir][ic];
            eigval[ir] -= ftmp;
            eigval[ic] += ftmp;
            A[ir][ic] = 0.0F;
            for (int j = 0; j < n; j++) {
              ftmp = eigvec[j][ir];
              eigvec[j][ir] = ftmp - sinphi * (eigvec[j][ic] + tanhalfphi * ftmp);
              eigvec[j][ic] = eigvec[j][ic] + sinphi * (ftmp - tanhalfphi * eigvec[j][ic]);
            }
            for (int j = 0; j <= ir - 1; j++) {
              ftmp = A[j][ir];
              A[j][ir] = ftmp - sinphi * (A[j][ic] + tanhalfphi * ftmp);
              A[j][ic] = A[j][ic] + sinphi * (ftmp - tanhalfphi * A[j][ic]);
            }
            for (int j = ir + 1; j <= ic - 1; j++) {
              ftmp = A[ir][j];
              A[ir][j] = ftmp - sinphi * (A[j][ic] + tanhalfphi * ftmp);
              A[j][ic] = A[j][ic] + sinphi * (ftmp - tanhalfphi * A[j][ic]);
            }
            for (int j = ic + 1; j < n; j++) {
              ftmp = A[ir][j];
              A[ir][j] = ftmp - sinphi * (A[ic][j] + tanhalfphi * ftmp);
              A[ic][j] = A[ic][j] + sinphi * (ftmp - tanhalfphi * A[ic][j]);
            }
          }
        }
      }
    }
  } while ((residue > 0.0F) && (ctr++ < kJacobiSweeps));
}

// fUpdateCalibration4INV: linear least squares for the sphere, |Bp|^2 = 2 V.Bp + (B^2 - |V|^2), by a 4x4
// inverse of X^T X; the fit error is the residual's RMS over 2 B^2, in percent.
void update_calibration_4inv(MagCalibration& cal) {
  const float fscaling = kMicroteslaPerCount / kDefaultB;
  set_identity(cal.trinvW);
  float fSumBp4 = 0.0F;
  for (int i = 0; i < 4; i++) {
    cal.vecB[i] = 0.0F;
    for (int j = i; j < 4; j++) cal.matA[i][j] = 0.0F;
  }
  std::int16_t iOffset[3] = {0, 0, 0};
  const int iCount = for_each_valid(cal, iOffset, [&](int j) {
    for (int k = 0; k < 3; k++) {
      cal.vecA[k] =
          static_cast<float>(static_cast<std::int32_t>(cal.BpFast[j][k]) - static_cast<std::int32_t>(iOffset[k])) *
          fscaling;
      cal.vecA[k + 3] = cal.vecA[k] * cal.vecA[k];
    }
    const float fBp2 = cal.vecA[3] + cal.vecA[4] + cal.vecA[5];
    fSumBp4 += fBp2 * fBp2;
    for (int k = 0; k < 3; k++) cal.vecB[k] += cal.vecA[k] * fBp2;
    cal.vecB[3] += fBp2;
    cal.matA[0][0] += cal.vecA[3];
    cal.matA[0][1] += cal.vecA[0] * cal.vecA[1];
    cal.matA[0][2] += cal.vecA[0] * cal.vecA[2];
    cal.matA[0][3] += cal.vecA[0];
    cal.matA[1][1] += cal.vecA[4];
    cal.matA[1][2] += cal.vecA[1] * cal.vecA[2];
    cal.matA[1][3] += cal.vecA[1];
    cal.matA[2][2] += cal.vecA[5];
    cal.matA[2][3] += cal.vecA[2];
  });
  cal.matA[3][3] = static_cast<float>(iCount);
  cal.MagBufferCount = static_cast<std::int16_t>(iCount);
  for (int i = 0; i < 4; i++) {
    for (int j = i; j < 4; j++) cal.matB[i][j] = cal.matB[j][i] = cal.matA[j][i] = cal.matA[i][j];
  }
  invert_in_place(cal.matB, 4);
  for (int i = 0; i < 4; i++) {
    cal.vecA[i] = 0.0F;
    for (int k = 0; k < 4; k++) cal.vecA[i] += cal.matB[i][k] * cal.vecB[k];
  }
  float fE = 0.0F;
  for (int i = 0; i < 4; i++) fE += cal.vecA[i] * cal.vecB[i];
  fE = fSumBp4 - 2.0F * fE;
  for (int i = 0; i < 4; i++) {
    cal.vecB[i] = 0.0F;
    for (int k = 0; k < 4; k++) cal.vecB[i] += cal.matA[i][k] * cal.vecA[k];
  }
  for (int i = 0; i < 4; i++) fE += cal.vecB[i] * cal.vecA[i];
  for (int k = 0; k < 3; k++) cal.trV[k] = 0.5F * cal.vecA[k];
  cal.trB = std::sqrt(cal.vecA[3] + cal.trV[0] * cal.trV[0] + cal.trV[1] * cal.trV[1] + cal.trV[2] * cal.trV[2]);
  cal.trFitErrorpc = std::sqrt(fE / static_cast<float>(cal.MagBufferCount)) * 100.0F / (2.0F * cal.trB * cal.trB);
  for (int k = 0; k < 3; k++)
    cal.trV[k] = cal.trV[k] * kDefaultB + static_cast<float>(iOffset[k]) * kMicroteslaPerCount;
  cal.trB *= kDefaultB;
}

// fUpdateCalibration7EIG: the axis-aligned ellipsoid as the eigenvector of the smallest eigenvalue of the
// 7x7 scatter of (x^2, y^2, z^2, x, y, z, 1).
void update_calibration_7eig(MagCalibration& cal) {
  const float fscaling = kMicroteslaPerCount / kDefaultB;
  for (int m = 0; m < 7; m++)
    for (int n = m; n < 7; n++) cal.matA[m][n] = 0.0F;
  std::int16_t iOffset[3] = {0, 0, 0};
  const int iCount = for_each_valid(cal, iOffset, [&](int j) {
    for (int k = 0; k < 3; k++) {
      cal.vecA[k + 3] =
          static_cast<float>(static_cast<std::int32_t>(cal.BpFast[j][k]) - static_cast<std::int32_t>(iOffset[k])) *
          fscaling;
      cal.vecA[k] = cal.vecA[k + 3] * cal.vecA[k + 3];
    }
    for (int m = 0; m < 6; m++) cal.matA[m][6] += cal.vecA[m];
    for (int m = 0; m < 6; m++)
      for (int n = m; n < 6; n++) cal.matA[m][n] += cal.vecA[m] * cal.vecA[n];
  });
  cal.matA[6][6] = static_cast<float>(iCount);
  cal.MagBufferCount = static_cast<std::int16_t>(iCount);
  for (int m = 1; m < 7; m++)
    for (int n = 0; n < m; n++) cal.matA[m][n] = cal.matA[n][m];
  eigencompute(cal.matA, cal.vecA, cal.matB, 7);
  int j = 0;
  for (int i = 1; i < 7; i++) {
    if (cal.vecA[i] < cal.vecA[j]) j = i;
  }
  for (int r = 0; r < 3; r++)
    for (int c = 0; c < 3; c++) cal.A[r][c] = 0.0F;
  float det = 1.0F;
  for (int k = 0; k < 3; k++) {
    cal.A[k][k] = cal.matB[k][j];
    det *= cal.A[k][k];
    cal.trV[k] = -0.5F * cal.matB[k + 3][j] / cal.A[k][k];
  }
  if (det < 0.0F) {
    negate_3x3(cal.A);
    cal.matB[6][j] = -cal.matB[6][j];
    det = -det;
  }
  float ftmp = -cal.matB[6][j];
  for (int k = 0; k < 3; k++) ftmp += cal.A[k][k] * cal.trV[k] * cal.trV[k];
  cal.trFitErrorpc = static_cast<float>(
      50.0F * std::sqrt(static_cast<float>(cfabs(cal.vecA[j]) / static_cast<float>(cal.MagBufferCount))) / cfabs(ftmp));
  scale_3x3(cal.A, std::pow(det, -(kOneThird)));
  cal.trB = std::sqrt(static_cast<float>(cfabs(ftmp))) * kDefaultB * std::pow(det, -(kOneSixth));
  set_identity(cal.trinvW);
  for (int k = 0; k < 3; k++) {
    cal.trinvW[k][k] = std::sqrt(static_cast<float>(cfabs(cal.A[k][k])));
    cal.trV[k] = cal.trV[k] * kDefaultB + static_cast<float>(iOffset[k]) * kMicroteslaPerCount;
  }
}

// fUpdateCalibration10EIG: the general ellipsoid as the eigenvector of the smallest eigenvalue of the
// 10x10 scatter of (x^2, 2xy, 2xz, y^2, 2yz, z^2, x, y, z, 1); invW = A^(1/2) by a second eigendecomposition.
void update_calibration_10eig(MagCalibration& cal) {
  const float fscaling = kMicroteslaPerCount / kDefaultB;
  for (int m = 0; m < 10; m++)
    for (int n = m; n < 10; n++) cal.matA[m][n] = 0.0F;
  std::int16_t iOffset[3] = {0, 0, 0};
  const int iCount = for_each_valid(cal, iOffset, [&](int j) {
    for (int k = 0; k < 3; k++) {
      cal.vecA[k + 6] =
          static_cast<float>(static_cast<std::int32_t>(cal.BpFast[j][k]) - static_cast<std::int32_t>(iOffset[k])) *
          fscaling;
    }
    cal.vecA[0] = cal.vecA[6] * cal.vecA[6];
    cal.vecA[1] = 2.0F * cal.vecA[6] * cal.vecA[7];
    cal.vecA[2] = 2.0F * cal.vecA[6] * cal.vecA[8];
    cal.vecA[3] = cal.vecA[7] * cal.vecA[7];
    cal.vecA[4] = 2.0F * cal.vecA[7] * cal.vecA[8];
    cal.vecA[5] = cal.vecA[8] * cal.vecA[8];
    for (int m = 0; m < 9; m++) cal.matA[m][9] += cal.vecA[m];
    for (int m = 0; m < 9; m++)
      for (int n = m; n < 9; n++) cal.matA[m][n] += cal.vecA[m] * cal.vecA[n];
  });
  cal.matA[9][9] = static_cast<float>(iCount);
  cal.MagBufferCount = static_cast<std::int16_t>(iCount);
  for (int m = 1; m < 10; m++)
    for (int n = 0; n < m; n++) cal.matA[m][n] = cal.matA[n][m];
  eigencompute(cal.matA, cal.vecA, cal.matB, 10);
  int j = 0;
  for (int i = 1; i < 10; i++) {
    if (cal.vecA[i] < cal.vecA[j]) j = i;
  }
  cal.A[0][0] = cal.matB[0][j];
  cal.A[0][1] = cal.A[1][0] = cal.matB[1][j];
  cal.A[0][2] = cal.A[2][0] = cal.matB[2][j];
  cal.A[1][1] = cal.matB[3][j];
  cal.A[1][2] = cal.A[2][1] = cal.matB[4][j];
  cal.A[2][2] = cal.matB[5][j];
  float det = determinant_3x3(cal.A);
  if (det < 0.0F) {
    negate_3x3(cal.A);
    for (int r = 6; r < 10; r++) cal.matB[r][j] = -cal.matB[r][j];
    det = -det;
  }
  invert_symmetric_3x3(cal.invA, cal.A);
  for (int k = 0; k < 3; k++) {
    cal.trV[k] = 0.0F;
    for (int m = 0; m < 3; m++) cal.trV[k] += cal.invA[k][m] * cal.matB[m + 6][j];
    cal.trV[k] *= -0.5F;
  }
  const float* v = cal.trV;
  cal.trB = std::sqrt(static_cast<float>(cfabs(
      cal.A[0][0] * v[0] * v[0] + 2.0F * cal.A[0][1] * v[0] * v[1] + 2.0F * cal.A[0][2] * v[0] * v[2] +
      cal.A[1][1] * v[1] * v[1] + 2.0F * cal.A[1][2] * v[1] * v[2] + cal.A[2][2] * v[2] * v[2] - cal.matB[9][j])));
  cal.trFitErrorpc = 50.0F *
                     std::sqrt(static_cast<float>(cfabs(cal.vecA[j]) / static_cast<float>(cal.MagBufferCount))) /
                     (cal.trB * cal.trB);
  for (int k = 0; k < 3; k++)
    cal.trV[k] = cal.trV[k] * kDefaultB + static_cast<float>(iOffset[k]) * kMicroteslaPerCount;
  cal.trB *= kDefaultB;
  scale_3x3(cal.A, std::pow(det, -(kOneThird)));
  cal.trB *= std::pow(det, -(kOneSixth));
  for (int r = 0; r < 3; r++)
    for (int c = 0; c < 3; c++) cal.matA[r][c] = cal.A[r][c];
  eigencompute(cal.matA, cal.vecA, cal.matB, 3);
  for (int c = 0; c < 3; c++) {
    const float ftmp = std::sqrt(std::sqrt(static_cast<float>(cfabs(cal.vecA[c]))));
    for (int r = 0; r < 3; r++) cal.matB[r][c] *= ftmp;
  }
  for (int r = 0; r < 3; r++) {
    for (int c = r; c < 3; c++) {
      cal.trinvW[r][c] = 0.0F;
      for (int k = 0; k < 3; k++) cal.trinvW[r][c] += cal.matB[r][k] * cal.matB[c][k];
      cal.trinvW[c][r] = cal.trinvW[r][c];
    }
  }
}

int choose_solver(int count, int forced) {
  if (forced != 0) {
    const int minimum = forced == 4 ? kMinimum4 : forced == 7 ? kMinimum7 : kMinimum10;
    return count >= minimum ? forced : 0;
  }
  if (count < kMinimum4) return 0;
  if (count < kMinimum7) return 4;
  if (count < kMinimum10) return 7;
  return 10;
}

RunOutcome run_calibration(MagCalibration& cal, int forced) {
  RunOutcome outcome;
  const int isolver = choose_solver(cal.count(), forced);
  if (isolver == 0) return outcome;
  outcome.solver = isolver;
  // "age the existing fit error to avoid one good calibration locking out future updates"
  if (cal.ValidMagCal) cal.FitErrorAge *= 1.02F;
  if (isolver == 4) {
    update_calibration_4inv(cal);
    if (cal.trFitErrorpc < 12.0F) cal.trFitErrorpc = 12.0F;
  } else if (isolver == 7) {
    update_calibration_7eig(cal);
    if (cal.trFitErrorpc < 7.5F) cal.trFitErrorpc = 7.5F;
  } else {
    update_calibration_10eig(cal);
  }
  if ((cal.trB >= kMinimumFieldUt) && (cal.trB <= kMaximumFieldUt)) {
    // accepted when: no calibration yet, or the fit error is at most the aged one, or a better solver with
    // a fit error of 4 % or less
    if ((cal.ValidMagCal == 0) || (cal.trFitErrorpc <= cal.FitErrorAge) ||
        ((isolver > cal.ValidMagCal) && (cal.trFitErrorpc <= 4.0F))) {
      cal.ValidMagCal = static_cast<std::int8_t>(isolver);
      cal.FitError = cal.trFitErrorpc;
      cal.FitErrorAge = cal.trFitErrorpc > 2.0F ? cal.trFitErrorpc : 2.0F;
      cal.B = cal.trB;
      cal.FourBsq = 4.0F * cal.trB * cal.trB;
      for (int i = 0; i < 3; i++) {
        cal.V[i] = cal.trV[i];
        for (int k = 0; k < 3; k++) cal.invW[i][k] = cal.trinvW[i][k];
      }
      outcome.accepted = true;
    }
  }
  return outcome;
}

std::array<float, 3> apply_calibration(const MagCalibration& cal, std::int16_t rawx, std::int16_t rawy,
                                       std::int16_t rawz) {
  const float x = (static_cast<float>(rawx) * kMicroteslaPerCount) - cal.V[0];
  const float y = (static_cast<float>(rawy) * kMicroteslaPerCount) - cal.V[1];
  const float z = (static_cast<float>(rawz) * kMicroteslaPerCount) - cal.V[2];
  return {x * cal.invW[0][0] + y * cal.invW[0][1] + z * cal.invW[0][2],
          x * cal.invW[1][0] + y * cal.invW[1][1] + z * cal.invW[1][2],
          x * cal.invW[2][0] + y * cal.invW[2][1] + z * cal.invW[2][2]};
}

}  // namespace magbench::motioncal
