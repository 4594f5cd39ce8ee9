/*
 * test_linalg.cpp — lib/linalg.c against Eigen 3.4 on random and structured matrices.
 *
 * Every comparison is |ours − eigen| <= ABS + REL·|eigen| with the scale of the problem in ABS
 * (e.g. ABS = 1e-12·||A||_F for eigenvalues), stated at each check. Eigenvectors and singular
 * vectors are compared through residuals and orthonormality (they are unique only up to sign,
 * and only for distinct values); for well-separated eigenvalues also directly, up to sign.
 */
#include <stdint.h>

#include "linalg.h"

#include <Eigen/Dense>

#include <cmath>
#include <cstdio>
#include <random>
#include <vector>

/* cmocka last: its macros (fail, ...) would clash with the C++ standard library. */
#include <setjmp.h>
#include <stdarg.h>
#include <stddef.h>
extern "C" {
#include <cmocka.h>
}

namespace
{

typedef Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor> MatR;
typedef Eigen::Matrix<double, 3, 3, Eigen::RowMajor> Mat3r;

bool near(double a, double b, double abs_tol, double rel_tol)
{
    return std::fabs(a - b) <= abs_tol + rel_tol * std::fabs(b);
}

MatR random_matrix(std::mt19937_64 &g, int m, int n)
{
    std::normal_distribution<double> N(0.0, 1.0);
    MatR a(m, n);
    for (int i = 0; i < m; ++i)
        for (int j = 0; j < n; ++j)
            a(i, j) = N(g);
    return a;
}

/* Symmetric test matrices: random, rank-deficient PSD (like EPnP's MᵀM), repeated eigenvalues,
 * strongly graded, diagonal. */
MatR symmetric_case(std::mt19937_64 &g, int n, int kind)
{
    MatR a = random_matrix(g, n, n);
    switch (kind) {
    case 0:
        return 0.5 * (a + a.transpose());
    case 1: { /* rank n/2 PSD */
        MatR b = random_matrix(g, n, std::max(1, n / 2));
        return b * b.transpose();
    }
    case 2: { /* eigenvalues {1, 1, 1, 2, 2, …} */
        Eigen::HouseholderQR<MatR> qr(a);
        MatR q = qr.householderQ();
        Eigen::VectorXd d(n);
        for (int i = 0; i < n; ++i)
            d[i] = 1.0 + (i >= n / 2);
        return q * d.asDiagonal() * q.transpose();
    }
    case 3: { /* eigenvalues spread over 1e-8 … 1e8 */
        Eigen::HouseholderQR<MatR> qr(a);
        MatR q = qr.householderQ();
        Eigen::VectorXd d(n);
        for (int i = 0; i < n; ++i)
            d[i] = std::pow(10.0, -8.0 + 16.0 * i / std::max(1, n - 1));
        return q * d.asDiagonal() * q.transpose();
    }
    default: {
        MatR d = MatR::Zero(n, n);
        for (int i = 0; i < n; ++i)
            d(i, i) = a(i, 0);
        return d;
    }
    }
}

void test_sym_eig(void **)
{
    std::mt19937_64 g(1);
    int cases = 0;
    for (int n = 1; n <= 12; ++n)
        for (int kind = 0; kind < 5; ++kind)
            for (int rep = 0; rep < 6; ++rep) {
                MatR a = symmetric_case(g, n, kind);
                if (rep == 4) a *= 1e-10;
                if (rep == 5) a *= 1e10;
                MatR work = a, vecs(n, n);
                Eigen::VectorXd vals(n);
                assert_int_equal(ckp__sym_eig(work.data(), n, vals.data(), vecs.data()), 0);
                Eigen::SelfAdjointEigenSolver<MatR> es(a);
                const double scale = a.norm();
                for (int i = 0; i < n; ++i) { /* abs 1e-12·||A||_F, rel 1e-12 */
                    assert_true(near(vals[i], es.eigenvalues()[i], 1e-12 * scale, 1e-12));
                    if (i > 0) assert_true(vals[i] >= vals[i - 1]);
                }
                /* residual ||A·v − λ·v|| <= 1e-12·||A||_F; orthonormal to 1e-12 */
                for (int k = 0; k < n; ++k)
                    assert_true((a * vecs.col(k) - vals[k] * vecs.col(k)).norm() <=
                                1e-12 * scale + 1e-300);
                assert_true((vecs.transpose() * vecs - MatR::Identity(n, n)).norm() <= 1e-12 * n);
                /* well separated eigenvalues: same vector up to sign (abs 1e-8) */
                for (int k = 0; k < n; ++k) {
                    double gap = 1e300;
                    for (int j = 0; j < n; ++j)
                        if (j != k)
                            gap =
                                std::min(gap, std::fabs(es.eigenvalues()[j] - es.eigenvalues()[k]));
                    if (gap > 1e-3 * scale)
                        assert_true(near(std::fabs(vecs.col(k).dot(es.eigenvectors().col(k))), 1.0,
                                         1e-8, 0.0));
                }
                ++cases;
            }
    std::printf("  sym_eig: %d matrices, n = 1..12\n", cases);
    /* Bad input. */
    double bad[4] = {1.0, NAN, NAN, 1.0}, v[2], e[4];
    assert_int_equal(ckp__sym_eig(bad, 2, v, e), -1);
    assert_int_equal(ckp__sym_eig(bad, 0, v, e), -1);
    assert_int_equal(ckp__sym_eig(bad, CKP__LINALG_MAX_N + 1, v, e), -1);
}

void test_svd3(void **)
{
    std::mt19937_64 g(2);
    for (int rep = 0; rep < 400; ++rep) {
        Mat3r a = random_matrix(g, 3, 3);
        int kind = rep % 8;
        if (kind == 1) a.col(2) = a.col(0) * 0.3 - a.col(1); /* rank 2 */
        if (kind == 2) {                                     /* rank 1 */
            Eigen::Vector3d u = random_matrix(g, 3, 1), w = random_matrix(g, 3, 1);
            a = u * w.transpose();
        }
        if (kind == 3) a.setZero();
        if (kind == 4)
            a = Eigen::AngleAxisd(1.0 + rep, Eigen::Vector3d(1, 2, 3).normalized())
                    .toRotationMatrix();
        if (kind == 5) a = Mat3r(Eigen::Vector3d(1.0, 1.0, -1.0).asDiagonal()); /* reflection */
        if (kind == 6) a *= 1e-150;
        if (kind == 7) a *= 1e120;
        Mat3r u, v;
        Eigen::Vector3d s;
        ckp__svd3(a.data(), u.data(), s.data(), v.data());
        Eigen::JacobiSVD<Mat3r> es(a, Eigen::ComputeFullU | Eigen::ComputeFullV);
        const double scale = std::max(a.norm(), 1e-300);
        for (int i = 0; i < 3; ++i) { /* abs 1e-14·||A||, rel 1e-13 */
            if (!near(s[i], es.singularValues()[i], 1e-14 * scale, 1e-13))
                std::printf("  svd3 rep %d kind %d: s[%d] = %.17g, Eigen %.17g\n", rep, kind, i,
                            s[i], es.singularValues()[i]);
            assert_true(near(s[i], es.singularValues()[i], 1e-14 * scale, 1e-13));
            if (i > 0) assert_true(s[i] <= s[i - 1]);
            assert_true(s[i] >= 0.0);
        }
        assert_true((u * s.asDiagonal() * v.transpose() - a).norm() <= 1e-14 * scale);
        assert_true((u.transpose() * u - Mat3r::Identity()).norm() <= 1e-13);
        assert_true((v.transpose() * v - Mat3r::Identity()).norm() <= 1e-13);
    }
}

void test_cholesky_and_inverse(void **)
{
    std::mt19937_64 g(3);
    for (int n = 1; n <= CKP__LINALG_MAX_N; ++n)
        for (int rep = 0; rep < 10; ++rep) {
            MatR b = random_matrix(g, n + 2, n);
            MatR a = b.transpose() * b + 0.1 * MatR::Identity(n, n);
            Eigen::VectorXd rhs = random_matrix(g, n, 1);
            Eigen::VectorXd ref = a.llt().solve(rhs);
            MatR work = a;
            Eigen::VectorXd x = rhs;
            assert_int_equal(ckp__cholesky_solve(work.data(), n, x.data()), 0);
            /* rel 1e-10 of ||x||, cond(A) stays below ~1e4 here */
            assert_true((x - ref).norm() <= 1e-10 * ref.norm() + 1e-14);
            MatR inv(n, n);
            assert_int_equal(ckp__spd_inverse(a.data(), n, inv.data()), 0);
            assert_true((inv - a.inverse()).norm() <= 1e-10 * a.inverse().norm());
        }
    double indef[4] = {1.0, 2.0, 2.0, 1.0}, rhs[2] = {1.0, 1.0}, out[4];
    double copy[4] = {1.0, 2.0, 2.0, 1.0};
    assert_int_equal(ckp__cholesky_solve(indef, 2, rhs), -1);
    assert_int_equal(ckp__spd_inverse(copy, 2, out), -1);
}

void test_lstsq(void **)
{
    std::mt19937_64 g(4);
    for (int n = 1; n <= 8; ++n)
        for (int m = n; m <= n + 8; ++m) {
            MatR a = random_matrix(g, m, n);
            Eigen::VectorXd b = random_matrix(g, m, 1), x(n);
            assert_int_equal(ckp__lstsq(a.data(), m, n, b.data(), x.data()), 0);
            Eigen::VectorXd ref = a.colPivHouseholderQr().solve(b);
            assert_true((x - ref).norm() <= 1e-11 * (ref.norm() + 1.0));
        }
    /* rank deficient -> failure */
    MatR a = random_matrix(g, 6, 3);
    a.col(2) = a.col(0) + a.col(1);
    Eigen::VectorXd b = random_matrix(g, 6, 1), x(3);
    assert_int_equal(ckp__lstsq(a.data(), 6, 3, b.data(), x.data()), -1);
    assert_int_equal(ckp__lstsq(a.data(), 2, 3, b.data(), x.data()), -1); /* m < n */
}

void test_mat3(void **)
{
    std::mt19937_64 g(5);
    for (int rep = 0; rep < 200; ++rep) {
        Mat3r a = random_matrix(g, 3, 3), b = random_matrix(g, 3, 3), c, inv;
        assert_true(near(ckp__det3(a.data()), a.determinant(), 1e-14, 1e-12));
        assert_int_equal(ckp__inv3(a.data(), inv.data()), 0);
        assert_true((inv - a.inverse()).norm() <= 1e-10 * a.inverse().norm());
        ckp__mat3_mul(a.data(), b.data(), c.data());
        assert_true((c - a * b).norm() <= 1e-14 * (a.norm() * b.norm()));
        ckp__mat3_mul_bt(a.data(), b.data(), c.data());
        assert_true((c - a * b.transpose()).norm() <= 1e-14 * (a.norm() * b.norm()));
    }
    Mat3r sing = Mat3r::Zero(), inv;
    sing(0, 0) = 1.0;
    assert_int_equal(ckp__inv3(sing.data(), inv.data()), -1);
}

void test_rodrigues(void **)
{
    std::mt19937_64 g(6);
    std::uniform_real_distribution<double> U(0.0, M_PI);
    const double special[] = {0.0,  1e-15, 1e-9,        1e-7,        1e-6,         2e-6,
                              1e-3, 1.0,   M_PI - 1e-3, M_PI - 1e-7, M_PI - 1e-12, M_PI};
    for (int rep = 0; rep < 400; ++rep) {
        Eigen::Vector3d axis = random_matrix(g, 3, 1);
        if (rep % 17 == 0) axis = Eigen::Vector3d::UnitX();
        if (rep % 19 == 0) axis = Eigen::Vector3d(0.0, -1.0, 0.0);
        axis.normalize();
        double th = (rep < 12) ? special[rep] : U(g);
        Eigen::Vector3d r = th * axis;
        Mat3r R, Rref = Eigen::AngleAxisd(th, axis).toRotationMatrix();
        ckp__rodrigues_to_mat(r.data(), R.data());
        assert_true((R - Rref).norm() <= 1e-14); /* abs 1e-14 (entries are O(1)) */
        Eigen::Vector3d back;
        ckp__mat_to_rodrigues(R.data(), back.data());
        Mat3r R2;
        ckp__rodrigues_to_mat(back.data(), R2.data());
        assert_true((R2 - R).norm() <= 1e-12); /* round trip, also at pi where r is ±axis·pi */
        if (th < M_PI - 1e-6) assert_true((back - r).norm() <= 1e-12 + 1e-12 * th);
        Mat3r Ra;
        Eigen::Vector3d scaled = 3.7 * axis; /* unnormalised axis */
        ckp__axis_angle_to_mat(scaled.data(), th, Ra.data());
        assert_true((Ra - Rref).norm() <= 1e-14);
    }
}

} // namespace

int main(void)
{
    const struct CMUnitTest tests[] = {
        cmocka_unit_test(test_sym_eig),
        cmocka_unit_test(test_svd3),
        cmocka_unit_test(test_cholesky_and_inverse),
        cmocka_unit_test(test_lstsq),
        cmocka_unit_test(test_mat3),
        cmocka_unit_test(test_rodrigues),
    };
    return cmocka_run_group_tests(tests, nullptr, nullptr);
}
