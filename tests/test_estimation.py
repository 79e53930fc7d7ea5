"""twin.measurements and twin.estimation: the reader's refusals name the column or row, the
soil and equilibrium maps against soil_variant and static_equilibrium, the filter on a
synthetic campaign (parameters within 3 standard errors, innovations with unit variance, the
smoother better than the filter) and the CLI."""
import dataclasses
import re
import warnings

import numpy as np
import pytest

import twin
from twin.analysis.calibration import soil_variant
from twin.estimation import SOIL_ORDER, Estimator, SoilMap, estimate, measurement_noise
from twin.kernels import load
from twin.measurements import MeasurementError, Measurements, read_measurements

needs_kernel = pytest.mark.skipif(load()[0] is None or not hasattr(load()[0].Kernel, "propagate_batch"),
                                  reason="the compiled kernel with batch propagation is needed")
CHANNELS = [f"{s}_acc_{a}" for s in "ABC" for a in "xy"] + ["Q4"]
TRUTH = {"horizontal_stiffness": 1.1, "vertical_stiffness": 0.9, "horizontal_damping": 1.2, "vertical_damping": 0.85}


def head(m, n):
    """The first ``n`` samples of the measurements ``m``."""
    return Measurements(m.t[:n], {k: v[:n] for k, v in m.channels.items()}, m.units)


def _write(path, text):
    path.write_text(text)
    return path


def test_reader_converts_units_and_keeps_gaps(tmp_path):
    p = _write(tmp_path / "m.csv", "t [s],Q4 [mm],A_acc_x [g],B_acc_y [cm/s^2]\n0,1,0.1,5\n0.01,2,nan,6\n0.02,3,0.3,\n")
    m = read_measurements(p)
    assert m.units == {"Q4": "m", "A_acc_x": "m/s^2", "B_acc_y": "m/s^2"}
    np.testing.assert_allclose(m.channels["Q4"], [1e-3, 2e-3, 3e-3])
    np.testing.assert_allclose(m.channels["A_acc_x"][[0, 2]], [0.980665, 2.941995])
    assert np.isnan(m.channels["A_acc_x"][1]) and np.isnan(m.channels["B_acc_y"][2])
    assert m.dt == pytest.approx(0.01)


def test_reader_mapping_and_round_trip(tmp_path):
    p = _write(tmp_path / "m.csv", "time,stroke,acc\n0,1,2\n0.5,3,4\n")
    m = read_measurements(p, channels={"stroke": "Q4", "acc": "A_acc_y"}, units={"time": "s", "stroke": "cm", "acc": "m/s^2"})
    np.testing.assert_allclose(m.channels["Q4"], [0.01, 0.03])
    back = read_measurements(m.to_csv(tmp_path / "back.csv"))
    np.testing.assert_allclose(back.channels["A_acc_y"], m.channels["A_acc_y"])


@pytest.mark.parametrize("text, needle", [
    ("t [s],Q4 [furlong]\n0,1\n1,2\n", "column 'Q4': unknown unit 'furlong'"),
    ("t [s],Q4 [m/s^2]\n0,1\n1,2\n", "column 'Q4' (Q4) is in 'm/s^2'"),
    ("t [s],Q4\n0,1\n1,2\n", "column 'Q4' gives no unit"),
    ("t [s],Q4 [m]\n0,1\n0.01,2\n0.02,3\n0.035,4\n0.04,5\n", "uneven sampling at row 4"),
    ("t [s],Q4 [m]\n0,1\n0.01,2\n0.01,3\n", "row 3"),
    ("t [s],Q4 [m]\n0,1\n0.01,abc\n0.02,3\n", "row 2 (line 3), column 'Q4 [m]': 'abc' is not a number"),
    ("t [s],Q4 [m]\n0,1\n0.01,2,7\n", "row 2 (line 3) has 3 values, the header 2 columns"),
])
def test_reader_refusals_name_the_column_or_row(tmp_path, text, needle):
    with pytest.raises(MeasurementError) as err:
        read_measurements(_write(tmp_path / "bad.csv", text))
    assert needle in str(err.value)


def test_noise_estimate_from_the_data():
    rng = np.random.default_rng(0)
    t = np.arange(4000) * 0.005
    signal = np.sin(2 * np.pi * 3 * t) + 0.5 * np.sin(2 * np.pi * 11 * t)
    m = Measurements(t, {"A_acc_x": signal + 0.02 * rng.standard_normal(t.size)}, {"A_acc_x": "m/s^2"})
    assert measurement_noise(m)["A_acc_x"] == pytest.approx(0.02, rel=0.06)


def test_soil_map_is_soil_variants():
    f = twin.Facility.bundled("eucentre_rocking")
    values = {"horizontal_stiffness": 1.1, "vertical_stiffness": 0.8, "horizontal_damping": 1.3,
              "vertical_damping": 0.7, "stiffness_tilt": 0.4, "damping_tilt": -0.3}
    K, C = SoilMap(f).sums(np.array([[values[n] for n in SOIL_ORDER]]))
    g = soil_variant(f, values)
    np.testing.assert_allclose(K[0], dataclasses.astuple(g.spring_sums), rtol=1e-12, atol=1e-6)
    np.testing.assert_allclose(C[0], dataclasses.astuple(g.dashpot_sums), rtol=1e-12, atol=1e-8)


@needs_kernel
def test_equilibrium_map_is_static_equilibrium():
    f = twin.Facility.eucentre()
    e = Estimator(f, ["vertical_stiffness", "stiffness_tilt"], record=twin.el_centro())
    values = {"vertical_stiffness": 0.8, "stiffness_tilt": 0.4}
    row = e._base.copy()
    row[[SOIL_ORDER.index(n) for n in values]] = list(values.values())
    offsets = e.equilibrium_map.offsets(row[None])[0]
    exact = twin.static_equilibrium(soil_variant(f, values)) - e.q_eq
    np.testing.assert_allclose(offsets, exact, atol=1e-10)
    assert np.abs(exact).max() > 1e-4  # the settlement does change


@pytest.fixture(scope="module")
def campaign():
    f = twin.Facility.eucentre()
    record = twin.el_centro()
    truth = twin.simulate(soil_variant(f, TRUTH), record, t_end=12.0)
    m = Measurements.from_result(truth, CHANNELS, relative_noise=0.02, seed=3)
    return f, record, truth, m


@needs_kernel
def test_estimate_recovers_the_soil_consistently(campaign, tmp_path):
    f, record, truth, m = campaign
    m = read_measurements(m.to_csv(tmp_path / "measured.csv"))
    # the noise the campaign added (the estimate from the data is checked below)
    sigma = {n: 0.02 * float(np.sqrt(np.mean(truth.channels()[n][0] ** 2))) for n in CHANNELS}
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # a well-specified campaign: no warning (consistency, channels, times)
        found = estimate(f, record, m, parameters=list(TRUTH), drive="stroke", noise=sigma)
    assert found.model_consistent and found.consistency.expected[0] < found.nis_mean < found.consistency.expected[1]
    for name, value in TRUTH.items():
        assert abs(found.parameters[name] / value - 1) < 0.01, (name, found.parameters[name])
        assert abs(found.parameters[name] - value) < 3 * found.standard_errors[name], name
    assert found.stats["tuning"]["chosen"] is None  # no model error: no disturbance states
    assert 0.9 < found.nis_mean < 1.1
    for name, (variance, acf) in found.innovation_whiteness(3).items():
        assert 0.85 < variance < 1.15 and max(abs(a) for a in acf) < 0.08, name
    truth_q = truth.channels()
    mine = found.result.channels()
    for c in ("Q1", "Q3"):
        error = np.sqrt(np.mean((mine[c][0] - truth_q[c][0]) ** 2)) / np.sqrt(np.mean(truth_q[c][0] ** 2))
        assert error < 0.01, (c, error)
    assert found.nees(truth) < 3.0
    assert found.result.peaks()["Q4"].abs > 0 and found.result.limit_checks()
    # from the data alone: El Centro's 100 Hz samples leave some signal in the 4th differences
    # (measured: 1.0-1.33 x the true noise, C_acc_x the worst; at 200 Hz, RSN753: 0.96-1.01)
    estimated = measurement_noise(m)
    for n in CHANNELS:
        assert 0.9 < estimated[n] / sigma[n] < 1.4, (n, estimated[n] / sigma[n])


@needs_kernel
def test_consistency_is_the_chi_square_band_or_the_adequate_bound(campaign):
    f, record, truth, m = campaign
    short = head(m, 201)
    found = estimate(f, record, short, parameters=list(TRUTH), tune=False, smoother=False)
    rng = np.random.default_rng(5)
    dof = np.full(short.t.size, len(CHANNELS))
    # the band against Wilson-Hilferty's chi-square(N) / N ~ (1 - 2 / (9 N) + z sqrt(2 / (9 N)))^3
    # (z of 99.95 %: 3.2905), good to ~1e-4 at N = 1407 (the plain normal 1 +- z sqrt(2 / N) is
    # 5e-3 off, the skew)
    N = int(dof.sum())
    band = dataclasses.replace(found, nis=rng.chisquare(len(CHANNELS), dof.size), nis_dof=dof).consistency
    c = 2 / (9 * N)
    np.testing.assert_allclose(band.expected, [(1 - c + z * np.sqrt(c)) ** 3 for z in (-3.2905, 3.2905)], rtol=1e-3)
    assert band.consistent and band.bound == twin.estimation.ADEQUATE_NIS and band.dof == N
    off = dataclasses.replace(found, nis=1.5 * rng.chisquare(len(CHANNELS), dof.size), nis_dof=dof)
    assert not off.model_consistent and "the model does not explain the measurements" in off.format()


def _shifted(m, by):
    return Measurements(m.t + by, dict(m.channels), m.units, source="shifted.csv")


@needs_kernel
def test_measurements_that_miss_the_record_are_refused_with_both_spans(campaign):
    f, record, truth, m = campaign
    late = _shifted(m, 100.0)
    expected = (f"estimate: shifted.csv: measurements span 100.0-{late.t[-1]:.1f} s, record 0.0-"
                f"{record.duration:.1f} s: no overlap")  # the file named (the Measurements' source)
    with pytest.raises(ValueError, match=re.escape(expected)):
        estimate(f, record, late, parameters=["horizontal_stiffness"])
    with pytest.raises(ValueError, match=r"estimate: shifted\.csv: measurements span -200\.0--188\.0 s, .*: no overlap"):
        estimate(f, record, _shifted(m, -200.0), parameters=["horizontal_stiffness"])
    with pytest.raises(ValueError, match=rf"Estimator: t0 = 60 s is outside the record's span 0\.0-{record.duration:.1f} s"):
        Estimator(f, ["horizontal_stiffness"], record=record, t0=60.0)


@needs_kernel
def test_samples_before_the_record_are_left_out_and_unpredicted_channels_named(campaign):
    f, record, truth, m = campaign
    keep = slice(0, 151)
    early = Measurements(m.t[keep] - 0.5, {**{k: v[keep] for k, v in m.channels.items()},
                                           "reference_acc": np.zeros(151)}, {**m.units, "reference_acc": "m/s^2"})
    with pytest.warns(UserWarning) as caught:
        found = estimate(f, record, early, parameters=["horizontal_stiffness"], tune=False, smoother=False)
    messages = [str(w.message) for w in caught]
    assert (f"estimate: measurements span -0.5-1.0 s, record 0.0-{record.duration:.1f} s: the 50 samples before the record's start "
            "are left out") in messages
    assert "estimate: channel(s) ['reference_acc'] are not used: the filter does not predict them" in messages
    assert found.t[0] == pytest.approx(0.0) and found.t.size == 101 and "reference_acc" not in found.innovations


@needs_kernel
@pytest.mark.parametrize("column", ["A_acc_z", "E_acc_x", "Q5"])
def test_a_column_that_is_no_channel_is_refused_by_name(campaign, column):
    f, record, truth, m = campaign
    typo = Measurements(m.t, {**m.channels, column: m.channels["A_acc_x"]}, {**m.units, column: "m/s^2"},
                        source="typo.csv")
    with pytest.raises(ValueError, match=rf"estimate: column\(s\) \['{column}'\] of typo.csv are no channel of "):
        estimate(f, record, typo, parameters=["horizontal_stiffness"])


@needs_kernel
def test_smoother_beats_the_filter(campaign):
    # the campaign's first 6 s (El Centro's strong motion): the RTS pass uses every later sample
    # whatever the span (measured: smoother / filter RMS error in Q3 0.28 over 6 s)
    f, record, truth, m = campaign
    m = head(m, 601)
    errors = {}
    for smoother in (False, True):
        found = estimate(f, record, m, parameters=list(TRUTH), smoother=smoother, tune=False)
        a, b = truth.channels()["Q3"][0][:601], found.result.channels()["Q3"][0]
        errors[smoother] = np.sqrt(np.mean((a - b) ** 2))
    assert errors[True] < errors[False]


@needs_kernel
def test_update_names_a_channel_it_cannot_predict():
    e = Estimator(twin.Facility.eucentre(), ["horizontal_stiffness"], record=twin.el_centro(), noise={"pressure_a": 1.0})
    with pytest.raises(ValueError, match="pressure_a"):
        e.update(0.02, {"pressure_a": 1.0})
    with pytest.raises(ValueError, match="oil_column_stiffness"):
        Estimator(twin.Facility.eucentre(), ["oil_column_stiffness"], record=twin.el_centro())


@needs_kernel
def test_cli_estimate(campaign, tmp_path, monkeypatch, capsys):
    import functools
    import json

    import twin.cli
    from twin.cli import main

    f, record, truth, m = campaign
    short = head(m, 801)
    path = short.to_csv(tmp_path / "measured.csv")
    # the campaign's soil has its vertical stiffness and dampings off the nominal too (TRUTH):
    # estimating the horizontal stiffness alone leaves a model that does not explain the data
    # (measured: NIS per degree of freedom 1.54 over 5607, the bound 1.3; with the vertical
    # stiffness estimated too, 0.51), which the run says and its summary records
    found = []  # the first run's estimate, which the second run (same file, same options) reuses

    @functools.wraps(estimate)  # the parser reads estimate's defaults
    def once(*args, **kwargs):
        if not found:
            found.append(estimate(*args, **kwargs))
        return found[0]

    monkeypatch.setattr(twin.cli, "estimate", once)
    with pytest.warns(UserWarning, match=r"the model does not explain the measurements: NIS per degree of "
                                         r"freedom 1\.\d+ over 5607 degrees of freedom, expected 0\.9\d+-1\.0\d+"):
        code = main(["estimate", str(path), "--parameters", "horizontal_stiffness", "--out", str(tmp_path / "out"),
                     "--plots"])
    assert code == 0
    assert (tmp_path / "out" / "response.csv").exists() and (tmp_path / "out" / "estimate.json").exists()
    assert (tmp_path / "out" / "plots" / "parameters.png").exists()
    summary = json.loads((tmp_path / "out" / "estimate.json").read_text())
    assert summary["model_consistent"] is False
    assert summary["consistency"]["nis_per_dof"] > summary["consistency"]["bound"] == 1.3
    # the estimated facility's file: the nominal soil with the estimated factor
    estimated = twin.Facility.from_files(None, tmp_path / "out" / "facility.toml")
    factor = summary["parameters"]["horizontal_stiffness"]
    nominal = soil_variant(twin.Facility.eucentre(), {"horizontal_stiffness": factor})
    assert np.array_equal(estimated.springs.coefficient, nominal.springs.coefficient)
    # a run that cannot write one of its files writes none of them (its estimate: the first run's)
    failing = tmp_path / "failing"
    failing.mkdir()
    (failing / "plots").write_text("a file where the plots' folder would go")
    assert main(["estimate", str(path), "--parameters", "horizontal_stiffness", "--out", str(failing),
                 "--plots"]) != 0
    assert sorted(p.name for p in failing.iterdir()) == ["plots"]
    # --specimen reaches the facility (a file that is not one is refused by name, nothing written)
    bad = tmp_path / "frame.toml"
    bad.write_text('[specimen]\nkind = "tower"\n')
    capsys.readouterr()
    assert main(["estimate", str(path), "--specimen", str(bad), "--out", str(tmp_path / "frame_out")]) == 2
    assert f"{bad}: field 'specimen.kind' = 'tower'" in capsys.readouterr().err  # not argparse's unknown option
    assert not (tmp_path / "frame_out").exists()


@needs_kernel
def test_cli_estimate_with_the_measured_force(force_campaign, tmp_path):
    import json

    from twin.cli import main

    *_, with_force = force_campaign
    short = head(with_force, 801)
    code = main(["estimate", str(short.to_csv(tmp_path / "measured.csv")), "--parameters", "horizontal_stiffness",
                 "--input", "actuator_force", "--out", str(tmp_path / "out")])
    assert code == 0
    summary = json.loads((tmp_path / "out" / "estimate.json").read_text())
    assert summary["stats"]["input"] == "actuator_force" and "actuator_force" in summary["noise"]


# --- against an independent route: the linear-Gaussian problem solved in the test ----------
# The twin at 1e-3 of El Centro is linear: a free run of `twin.simulate` agrees with the exact
# discretisation of `twin.linearize(drive="stroke")` below to ~1e-6 of each channel's peak
# (measured: Q1..Q4 <= 2.6e-5 of their peaks, the accelerations <= 1.2e-6), and the amplitude
# does not change the filters' differences (measured the same at 1e-4 and 1e-2: they come from
# linearize's Jacobian against the kernel's accelerations, ~1e-5 of the noise in the measurement
# function), so the sigma-point filter must reproduce the plain Kalman filter, and its RTS
# smoother the batch MAP solution, to far below one standard deviation.
LINEAR_CHANNELS = ["A_acc_x", "A_acc_y", "B_acc_x", "C_acc_y", "Q4"]
LINEAR_PROCESS = {"Q1": 1e-3, "Q2": 1e-3, "Q3": 1e-4, "Q4": 1e-2}  # white accelerations [unit/s^2/sqrt(Hz)]


@pytest.fixture(scope="module")
def linear_problem():
    from scipy.linalg import expm

    from twin.estimation import filtered_states, rts_smooth

    f, record, scale, duration = twin.Facility.eucentre(), twin.el_centro(), 1e-3, 3.0
    truth = twin.simulate(f, record, scale=scale, t_end=duration)
    m = Measurements.from_result(truth, LINEAR_CHANNELS, relative_noise=0.02, seed=11)
    sigma = {c: 0.02 * float(np.sqrt(np.mean(truth.channels()[c][0] ** 2))) for c in LINEAR_CHANNELS}
    est = Estimator(f, [], record=record, scale=scale, noise=sigma, process_noise=LINEAR_PROCESS)
    P0 = est.cov * np.outer(est.D, est.D)  # the filter's prior (zero mean), unscaled
    est.run(m, LINEAR_CHANNELS)
    scaling = np.outer(est.D, est.D)
    Xf, Pf = filtered_states(est)
    Xs, Ps = rts_smooth(est)
    # the linear model, discretised exactly over one sample: the input u = (r, r') is linear
    # between the record's samples (the drive's command k4 r + d4 r' is, `twin.drive.Drive`), so
    # the augmented matrix [[A h, B h, 0], [0, 0, I], [0, 0, 0]] gives e^(A h) and the input's
    # two integrals (its value at the start, its increment over the sample)
    lm = twin.linearize(f, drive="stroke")
    d = est.drive_input
    np.testing.assert_allclose(d.command, f.oil_column_stiffness * d.reference.disp
                               + f.oil_column_damping * d.reference.vel, rtol=1e-12, atol=1e-6)
    u = np.column_stack([d.reference.disp, d.reference.vel])
    n, k_in, h = lm.A.shape[0], 2, float(d.t[1] - d.t[0])
    M = np.zeros((n + 2 * k_in, n + 2 * k_in))
    M[:n, :n], M[:n, n:n + k_in], M[n:n + k_in, n + k_in:] = lm.A * h, lm.B * h, np.eye(k_in)
    E = expm(M)
    Phi, G0, G1 = E[:n, :n], E[:n, n:n + k_in], E[:n, n + k_in:]
    N = m.t.size
    g = np.array([G0 @ u[k] + G1 @ (u[k + 1] - u[k]) for k in range(N - 1)])
    rows = [lm.output_index(c) for c in LINEAR_CHANNELS]
    C, D = lm.C[rows], lm.D[rows]
    # white acceleration on each coordinate, integrated over the sample as on a free mass (the
    # estimator's stated model of its process noise): [[h^3/3, h^2/2], [h^2/2, h]] x density^2
    nv = lm.nv
    a = np.array([LINEAR_PROCESS[c] ** 2 for c in lm.coordinate_names])
    Q = np.zeros((n, n))
    i = np.arange(nv)
    Q[i, i], Q[i, nv + i], Q[nv + i, i], Q[nv + i, nv + i] = a * h ** 3 / 3, a * h ** 2 / 2, a * h ** 2 / 2, a * h
    R = np.diag([sigma[c] ** 2 for c in LINEAR_CHANNELS])
    Y = np.column_stack([m.channels[c] for c in LINEAR_CHANNELS])
    return dict(est=est, Xf=Xf * est.D, Pf=Pf * scaling, Xs=Xs * est.D, Ps=Ps * scaling, P0=P0, Phi=Phi, g=g,
                C=C, D=D, u=u[:N], Q=Q, R=R, Y=Y, N=N, n=n)


@needs_kernel
def test_sigma_point_filter_is_the_kalman_filter_on_the_linear_twin(linear_problem):
    p = linear_problem
    x, P = np.zeros(p["n"]), p["P0"].copy()
    means, covs = [], []
    for k in range(p["N"]):
        if k:
            x, P = p["Phi"] @ x + p["g"][k - 1], p["Phi"] @ P @ p["Phi"].T + p["Q"]
        S = p["C"] @ P @ p["C"].T + p["R"]
        K = np.linalg.solve(S, p["C"] @ P).T
        x = x + K @ (p["Y"][k] - p["C"] @ x - p["D"] @ p["u"][k])
        P = P - K @ S @ K.T
        means.append(x)
        covs.append(P)
    means, covs = np.array(means), np.array(covs)
    sd = np.sqrt(np.einsum("kii->ki", covs))
    # means: measured <= 4e-4 standard deviations (the model differences above); a wrong gain,
    # noise or prediction would be O(1)
    assert np.max(np.abs(p["Xf"] - means) / sd) < 3e-3
    # covariances, independent of the data: measured 5e-7 (standard deviations, relative) and
    # 1e-6 (correlations), the kernel's rtol 1e-6 (1e-8 at rtol 1e-8)
    np.testing.assert_allclose(np.sqrt(np.einsum("kii->ki", p["Pf"])), sd, rtol=1e-5)
    unit = sd[:, :, None] * sd[:, None, :]
    assert np.max(np.abs(p["Pf"] / unit - covs / unit)) < 1e-5
    # not vacuous: the measurements do hold the states, far below the open loop's spread
    P = p["P0"].copy()
    for _ in range(p["N"] - 1):
        P = p["Phi"] @ P @ p["Phi"].T + p["Q"]
    assert np.all(sd[-1] < 0.5 * np.sqrt(np.diag(P)))


@needs_kernel
def test_rts_smoother_is_the_batch_map_solution_of_the_linear_twin(linear_problem):
    """For a linear-Gaussian model the RTS smoother's means are the minimiser of
    |x0|^2_P0^-1 + sum |x(k+1) - Phi x(k) - g(k)|^2_Q^-1 + sum |y(k) - C x(k) - D u(k)|^2_R^-1,
    its covariances the diagonal blocks of the inverse of that problem's Hessian: the stacked
    normal equations, solved here in one dense system."""
    p = linear_problem
    n, N, Phi = p["n"], p["N"], p["Phi"]
    Qi, Ri = np.linalg.inv(p["Q"]), np.linalg.inv(p["R"])
    H, b = np.zeros((n * N, n * N)), np.zeros(n * N)

    def at(k):
        return slice(n * k, n * (k + 1))

    H[at(0), at(0)] += np.linalg.inv(p["P0"])
    for k in range(N):
        H[at(k), at(k)] += p["C"].T @ Ri @ p["C"]
        b[at(k)] += p["C"].T @ Ri @ (p["Y"][k] - p["D"] @ p["u"][k])
        if k < N - 1:
            H[at(k), at(k)] += Phi.T @ Qi @ Phi
            H[at(k + 1), at(k + 1)] += Qi
            H[at(k), at(k + 1)] -= Phi.T @ Qi
            H[at(k + 1), at(k)] -= Qi @ Phi
            b[at(k)] -= Phi.T @ Qi @ p["g"][k]
            b[at(k + 1)] += Qi @ p["g"][k]
    scale = np.tile(p["est"].D, N)  # conditioning: the filter's own scales
    Hs = H * np.outer(scale, scale)
    x_map = (np.linalg.solve(Hs, b * scale) * scale).reshape(N, n)
    sd_map = np.sqrt(np.diag(np.linalg.inv(Hs))).reshape(N, n) * p["est"].D
    # measured: 3e-4 standard deviations (means), 7e-8 (standard deviations)
    assert np.max(np.abs(p["Xs"] - x_map) / sd_map) < 3e-3
    np.testing.assert_allclose(np.sqrt(np.einsum("kii->ki", p["Ps"])), sd_map, rtol=1e-6)  # measured 7e-8
    # not vacuous: the smoothed states differ from the filtered ones by far more than that
    # (measured up to 0.6 of a standard deviation)
    assert np.max(np.abs(p["Xs"] - p["Xf"]) / sd_map) > 0.1


# --- the measured actuator force as the input ----------------------------------------------
# The twin's stroke drive commands k4 r + d4 r' linear between the record's samples, so the
# force it makes has a kink at every sample that no reconstruction from 100 Hz samples follows
# (measured: the force-driven model on the true soil 4 % RMS off in Q1, linear or spline); a real
# piston's stroke is smooth. The synthetic truth therefore runs on the record resampled x 10 by a
# cubic spline (a smooth stroke), its channels kept at the original 100 Hz.
def _smooth_record(record, factor=10):
    from scipy.interpolate import CubicSpline

    t = np.arange(record.acc.size) * record.dt
    fine = np.arange((record.acc.size - 1) * factor + 1) * record.dt / factor
    return twin.Record(record.dt / factor, CubicSpline(t, record.acc)(fine), f"{record.name} (cubic x {factor})")


@pytest.fixture(scope="module")
def force_campaign():
    f = twin.Facility.eucentre()
    record = twin.el_centro()
    smooth = _smooth_record(record)
    # the real oil column 20 % stiffer than the model's: the record's stroke drive is wrong
    real = soil_variant(f, TRUTH).modified(oil_column_stiffness=1.2 * f.oil_column_stiffness, note="test: k4 x 1.2")
    truth = twin.simulate(real, smooth, t_end=12.0)
    every = slice(None, None, 10)
    m = Measurements.from_result(truth, CHANNELS, relative_noise=0.02, seed=3)
    force = Measurements.from_result(truth, ["actuator_force"], relative_noise=0.01, seed=4)
    channels = {n: v[every] for n, v in m.channels.items()}
    measured = Measurements(m.t[every], channels, m.units)
    with_force = Measurements(m.t[every], {**channels, "actuator_force": force.channels["actuator_force"][every]},
                              {**m.units, "actuator_force": "N"})
    return f, record, smooth, truth, measured, with_force


@needs_kernel
def test_measured_force_as_input_is_unbiased_where_the_record_drive_is_wrong(force_campaign, tmp_path):
    # the campaign's first 3 s (El Centro's strong motion: the soil's and the oil column's terms
    # at their largest; the tuning's window then spans all of it). Measured over 12 s: kh 1.1013
    # +- 0.0019, kv 0.8997 +- 0.0007, dh 1.1998 +- 0.0016, dv 0.8508 +- 0.0008 (all within 0.12 %
    # and 1 standard error); over 6 s: within 0.12 % and 1 standard error too, the record's drive
    # 95 % off at worst, Q1 1.0 % RMS off by the force and 46 % by the drive; over 3 s: within
    # 0.12 % and 0.8 standard error, the drive 72 % off at worst, Q1 0.8 % and 40 % RMS off, the
    # drive's tuning the same search (NIS/dof 238 without disturbance, 2.6 at level 30, 0.66 at 100)
    f, record, smooth, truth, measured, with_force = force_campaign
    measured = head(measured, 301)
    with_force = read_measurements(head(with_force, 301).to_csv(tmp_path / "measured.csv"))
    by_force = estimate(f, record, with_force, parameters=list(TRUTH), input="actuator_force")
    for name, value in TRUTH.items():
        assert abs(by_force.parameters[name] / value - 1) < 0.05, (name, by_force.parameters[name])
        assert abs(by_force.parameters[name] - value) < 3 * by_force.standard_errors[name], name
    assert by_force.stats["input"] == "actuator_force"
    assert "actuator_force" not in by_force.innovations  # the input is not also a measurement
    assert by_force.noise["actuator_force"] > 0
    # the record's drive (the very record the truth ran, k4 the nominal's): measured over 12 s: kh +105 %,
    # kv +75 %, Q1 47 % RMS off
    by_drive = estimate(f, smooth, measured, parameters=list(TRUTH), drive="stroke")
    worst = {k: max(abs(e.parameters[n] / v - 1) for n, v in TRUTH.items()) for k, e in (("force", by_force),
                                                                                         ("drive", by_drive))}
    assert worst["drive"] > 0.1 and worst["force"] < 0.2 * worst["drive"], worst
    a = truth.channels()["Q1"][0][::10][:301]
    errors = {k: np.sqrt(np.mean((e.result.channels()["Q1"][0] - a) ** 2)) / np.sqrt(np.mean(a * a))
              for k, e in (("force", by_force), ("drive", by_drive))}
    assert errors["force"] < 0.02 and errors["force"] < errors["drive"], errors


@needs_kernel
def test_measured_force_linear_between_samples_is_biased(force_campaign):
    """Why the spline: the chord of the force between 100 Hz samples is ~4 % off at the oil
    column's 11 Hz; measured kh +3.3 % (18 standard errors) linearly, +0.12 % with the spline
    over 12 s; over the first 6 s, used here (a bias's z grows as sqrt(span)), +3.3 % (13.6
    standard errors) linearly, +0.05 % (0.2) with the spline."""
    f, record, _, _, _, with_force = force_campaign
    with_force = head(with_force, 601)
    linear = estimate(f, record, with_force, parameters=list(TRUTH), input="actuator_force",
                      force_upsampling=1, smoother=False, tune=False)
    spline = estimate(f, record, with_force, parameters=list(TRUTH), input="actuator_force",
                      smoother=False, tune=False)
    z = {k: abs(e.parameters["horizontal_stiffness"] - 1.1) / e.standard_errors["horizontal_stiffness"]
         for k, e in (("linear", linear), ("spline", spline))}
    bias = {k: abs(e.parameters["horizontal_stiffness"] / 1.1 - 1) for k, e in (("linear", linear), ("spline", spline))}
    assert bias["spline"] < 0.01 and z["spline"] < 3 and z["linear"] > 3 * z["spline"] and z["linear"] > 5, (bias, z)


@needs_kernel
def test_measured_force_input_refusals():
    f, record = twin.Facility.eucentre(), twin.el_centro()
    t = np.arange(200) * 0.01
    good = {"A_acc_x": np.sin(t), "actuator_force": 1e3 * np.cos(t)}
    units = {"A_acc_x": "m/s^2", "actuator_force": "N"}
    gap = dict(good, actuator_force=good["actuator_force"].copy())
    gap["actuator_force"][[57, 90]] = np.nan
    with pytest.raises(ValueError, match=r"'actuator_force' has a gap at t = 0\.57 s"):
        estimate(f, record, Measurements(t, gap, units), parameters=["horizontal_stiffness"], input="actuator_force")
    with pytest.raises(ValueError, match="no channel 'actuator_force'"):
        estimate(f, record, Measurements(t, {"A_acc_x": good["A_acc_x"]}, {"A_acc_x": "m/s^2"}),
                 parameters=["horizontal_stiffness"], input="actuator_force")
    e = Estimator(f, ["horizontal_stiffness"], record=record, input="actuator_force",
                  force=(t, good["actuator_force"]), noise={"actuator_force": 10.0})
    with pytest.raises(ValueError, match="'actuator_force' is the filter's input"):
        e.channel_plan(["actuator_force"])
    # the model has no oil column; the force's noise is process noise, through M^-1 on all of Q1..Q4
    assert e.model.oil_column_stiffness == 0.0 and e.model.oil_column_damping == 0.0
    density = e.acceleration_density
    assert np.all(np.abs(np.diag(density)) > 0) and abs(density[0, 3]) > 0
    with pytest.raises(ValueError, match="input = 'stroke'"):
        Estimator(f, [], record=record, input="stroke")


@needs_kernel
def test_force_driven_equilibria_hold_the_slide():
    """Each parameter point's equilibrium keeps Q4 at the nominal Q4_eq and balances Q1..Q3 under
    the static force (the nominal oil column's -k4 Q4_eq), in the model without oil column."""
    f, record = twin.Facility.eucentre(), twin.el_centro()
    q_eq = twin.static_equilibrium(f)
    static = -f.oil_column_stiffness * q_eq[3]
    t = np.arange(100) * 0.01
    e = Estimator(f, ["vertical_stiffness", "stiffness_tilt"], record=record, input="actuator_force",
                  force=(t, np.full(t.size, static)))
    row = e._base.copy()
    row[[SOIL_ORDER.index("vertical_stiffness"), SOIL_ORDER.index("stiffness_tilt")]] = (0.8, 0.4)
    offsets = e.equilibrium_map.offsets(row[None])
    assert offsets[0, 3] == 0.0 and np.abs(offsets[0, :3]).max() > 1e-4
    K, C = e.soil.sums(row[None])
    z = np.zeros((2, e.layout.size))
    z[0, :e.nv] = offsets[0]
    qdd = e._k.rhs_batch(0.5, z, np.vstack([K, K]), np.vstack([C, C]))[:, e.nv:2 * e.nv]
    # at the held equilibrium Q1..Q3 are at rest (the nominal equilibrium is not: ~g x the settlement change)
    assert np.abs(qdd[0, :3]).max() < 1e-6 * np.abs(qdd[1, :3]).max(), qdd
