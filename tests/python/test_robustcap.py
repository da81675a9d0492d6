"""The robustcap Python module (python/robustcap_module.cpp) against the CLI, bit for bit.

The sensor file comes from `robustcap synth` (the bundled CMU clip 131_03, seed 7, a vision
failure that walks the estimator through all three confidence regimes); `robustcap run` writes the
reference results, and the module must return the same float32 arrays, np.array_equal, whether it
reads the file, takes the arrays, or is stepped frame by frame. The error tests check that
robustcap's messages reach Python as robustcap.Error (a ValueError with a `kind`) naming the file
or the array and the expected shape.

Run by CTest (python/CMakeLists.txt) as

    PYTHONPATH=build/python ROBUSTCAP_CLI=build/robustcap /usr/bin/python3 -m pytest tests/python

ROBUSTCAP_CLI defaults to build/robustcap, ROBUSTCAP_SOURCE_DIR to this checkout. A missing CLI
fails the comparisons (it is never a skip).
"""
import os
import subprocess
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import pytest

try:
    import robustcap
except ImportError as error:  # say how, rather than only "No module named"
    raise ImportError(f"{error}: build the module (cmake --build build --target robustcap_python) and run with "
                      "PYTHONPATH=build/python (docs/python.md)") from error

SOURCE_DIR = Path(os.environ.get("ROBUSTCAP_SOURCE_DIR", Path(__file__).resolve().parents[2]))
CLI = Path(os.environ.get("ROBUSTCAP_CLI", SOURCE_DIR / "build" / "robustcap"))
CLIP = SOURCE_DIR / "data" / "cmu" / "131_03.bvh"
DEFAULT_MODEL = SOURCE_DIR / "models" / "default.safetensors"
AUTHORS_PT = SOURCE_DIR / "tests" / "data" / "reference" / "w64" / "weights.pt"
AMASS = SOURCE_DIR / "tests" / "data" / "motion" / "amass_smpl_frame_rate.npz"
NOT_A_SENSOR_FILE = SOURCE_DIR / "tests" / "data" / "eval" / "sensors" / "walk_a.npz"  # truth only
SEED = 7
VISION = "occlude:left_arm:150-260,lost:300-360"
RESULT_KEYS = ("pose", "tran", "confidence", "contact")
RESULT_SHAPES = {"pose": (24, 3, 3), "tran": (3,), "confidence": (), "contact": (2,)}


def cli(*args):
    assert CLI.is_file(), f"the robustcap CLI is not built at {CLI} (set ROBUSTCAP_CLI)"
    done = subprocess.run([str(CLI), *map(str, args)], capture_output=True, text=True)
    assert done.returncode == 0, f"robustcap {' '.join(map(str, args))}: exit {done.returncode}\n{done.stderr}"
    return done


def assert_same_result(module_result, cli_file):
    """Every result array of the module equal, bit for bit, to the CLI's file (dtype and shape too)."""
    with np.load(cli_file) as expected:
        assert sorted(expected.files) == sorted(RESULT_KEYS)
        frames = expected["pose"].shape[0]
        for key in RESULT_KEYS:
            got = getattr(module_result, key)
            want = expected[key]
            assert got.dtype == np.float32 and want.dtype == np.float32, key
            assert got.shape == (frames, *RESULT_SHAPES[key]), key
            assert np.array_equal(got, want), f"{key}: max |diff| {np.abs(got - want).max()}"


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    """The CLI's sensor file and its results: default, IMU only, live + reprojection without the
    floor, the authors' .pt checkpoint format, and a sensor file that knows first_tran."""
    d = tmp_path_factory.mktemp("cli")
    f = {"sensors": d / "sensors.npz", "sensors_first_tran": d / "sensors_first_tran.npz"}
    cli("synth", CLIP, "--seed", SEED, "--vision", VISION, "-q", "-o", f["sensors"])
    cli("synth", CLIP, "--seed", SEED, "--vision", VISION, "--first-tran", "-q", "-o", f["sensors_first_tran"])
    runs = {
        "default": (f["sensors"], []),
        "no_vision": (f["sensors"], ["--no-vision"]),
        "live_reproj_no_floor": (f["sensors"], ["--live", "--reproj", "--no-floor"]),
        "authors_pt": (f["sensors"], ["--weights", AUTHORS_PT]),
        "first_tran": (f["sensors_first_tran"], []),
    }
    for name, (sensors, flags) in runs.items():
        f[name] = d / f"result_{name}.npz"
        cli("run", sensors, "-q", *flags, "-o", f[name])
    return f


@pytest.fixture(scope="module")
def weights():
    return robustcap.Weights(DEFAULT_MODEL)


def live_reproj_no_floor():
    o = robustcap.EstimatorOptions.live_values()
    o.use_reprojection = True
    o.use_flat_floor = False
    return o


# --- bit for bit against the CLI ------------------------------------------------------------


def test_run_sequence_on_the_sensor_file_matches_cli_run(files, weights):
    result = robustcap.run_sequence(files["sensors"], weights)
    assert_same_result(result, files["default"])
    # The clip exercises every branch of the confidence lerp, not only the IMU path.
    counts = result.regime_counts()
    assert min(counts.values()) > 0, counts
    assert sum(counts.values()) == len(result)


@pytest.mark.parametrize(
    "run, kwargs",
    [
        ("no_vision", {"no_vision": True}),
        ("live_reproj_no_floor", {"options": "live_reproj_no_floor"}),
        ("first_tran", {}),
    ],
)
def test_run_sequence_options_match_cli_flags(files, weights, run, kwargs):
    if kwargs.get("options") == "live_reproj_no_floor":
        kwargs = {"options": live_reproj_no_floor()}
    sensors = files["sensors_first_tran"] if run == "first_tran" else files["sensors"]
    assert_same_result(robustcap.run_sequence(sensors, weights, **kwargs), files[run])


def test_default_weights_are_the_bundled_model(files):
    assert Path(robustcap.default_weights_path()).resolve() == DEFAULT_MODEL.resolve()
    assert_same_result(robustcap.run_sequence(files["sensors"]), files["default"])


def test_authors_pt_checkpoint_matches_cli_run(files):
    w = robustcap.Weights(AUTHORS_PT)
    assert w.widths == {"rnn2": 64, "rnn3": 64, "rnn4": 64, "rnn6": 64, "rnn7": 64, "rnn8": 64}
    assert_same_result(robustcap.run_sequence(files["sensors"], w), files["authors_pt"])


@pytest.mark.parametrize("precision", ["bf16", "int8"])
def test_precision_matches_cli_run(files, weights, precision, tmp_path):
    """Weights(path, precision=...) and Weights.with_precision run what `robustcap run --precision`
    writes, bit for bit; the result is near the fp32 one and not equal to it."""
    out = tmp_path / f"{precision}.npz"
    cli("run", files["sensors"], "-q", "--precision", precision, "-o", out)
    w = robustcap.Weights(DEFAULT_MODEL, precision=precision)
    assert w.precision == precision and weights.precision == "fp32"
    result = robustcap.run_sequence(files["sensors"], w)
    assert_same_result(result, out)
    assert_same_result(robustcap.run_sequence(files["sensors"], weights.with_precision(precision)), out)
    with np.load(files["default"]) as fp32:
        assert not np.array_equal(result.pose, fp32["pose"])
        assert np.abs(result.pose - fp32["pose"]).max() < 0.5


def test_unknown_precision_raises():
    with pytest.raises(robustcap.Error, match="int4"):
        robustcap.Weights(DEFAULT_MODEL, precision="int4")


REFERENCE = SOURCE_DIR / "tests" / "data" / "reference"


@pytest.mark.parametrize("sequence", ["seq_a_first_frame", "seq_b_first_tran", "seq_c_long_occlusion",
                                      "seq_d_first_frame_occluded"])
def test_reference_sequences_match_cli_run(sequence, tmp_path):
    """The authors' reference sequences (tests/data/reference/w64, their weights and the SMPL-layout
    stand-in body), as the sensor file `robustcap run` reads: the module's result is the CLI's."""
    with np.load(REFERENCE / "w64" / f"{sequence}.npz") as ref:
        arrays = {"imu_ori": ref["oric"], "imu_acc": ref["accc"], "kp2d": ref["j2dc"], "gravity": ref["gravityc"],
                  "fps": np.float64(60.0), "first_frame": np.bool_(ref["first_frame"][0])}
        if ref["has_first_tran"][0]:
            arrays["first_tran"] = ref["first_tran"][0].astype(np.float32)
    sensors = tmp_path / "sensors.npz"
    np.savez(sensors, **arrays)
    body = REFERENCE / "smpl_synth.npz"
    cli("run", sensors, "-q", "--weights", AUTHORS_PT, "--body", body, "-o", tmp_path / "cli.npz")
    result = robustcap.run_sequence(sensors, robustcap.Weights(AUTHORS_PT), robustcap.Body.load_smpl(body))
    assert_same_result(result, tmp_path / "cli.npz")


def test_run_sequence_on_numpy_arrays_matches_cli_run(files, weights):
    with np.load(files["sensors"]) as s:
        recording = robustcap.SensorRecording(
            s["imu_ori"], s["imu_acc"], s["kp2d"], gravity=s["gravity"], first_frame=bool(s["first_frame"]))
    assert recording.imu_ori.shape == (len(recording), 6, 3, 3)
    assert_same_result(robustcap.run_sequence(recording, weights), files["default"])


def test_estimator_step_by_step_matches_cli_run(files, weights):
    recording = robustcap.read_sensor_file(files["sensors"])
    estimator = robustcap.Estimator(weights)
    estimator.reset()
    estimator.set_gravity(recording.gravity)
    T = len(recording)
    out = {k: np.empty((T, *RESULT_SHAPES[k]), np.float32) for k in RESULT_KEYS}
    for t in range(T):
        e = estimator.step(recording.imu_ori[t], recording.imu_acc[t], recording.kp2d[t],
                           first_frame=(t == 0 and recording.first_frame))
        assert e.pose.shape == (24, 3, 3) and e.pose.dtype == np.float32
        out["pose"][t], out["tran"][t], out["contact"][t] = e.pose, e.tran, e.contact
        out["confidence"][t] = e.confidence
        assert e.regime in (robustcap.REGIME_LOW, robustcap.REGIME_LERP, robustcap.REGIME_HIGH)
    assert_same_result(SimpleNamespace(**out), files["default"])
    # The estimator's own run_sequence resets it: the same arrays again after the steps above.
    assert_same_result(estimator.run_sequence(recording), files["default"])


def test_comparison_sees_a_difference(files, weights):
    """The bit-for-bit check can fail: a single changed keypoint confidence changes the output."""
    with np.load(files["sensors"]) as s:
        kp2d = s["kp2d"].copy()
        kp2d[100, :, 2] = 0.0  # one frame without vision
        recording = robustcap.SensorRecording(s["imu_ori"], s["imu_acc"], kp2d, gravity=s["gravity"])
    with pytest.raises(AssertionError):
        assert_same_result(robustcap.run_sequence(recording, weights), files["default"])


def test_result_files_round_trip_with_the_cli(files, weights, tmp_path):
    result = robustcap.read_result_file(files["default"])
    assert_same_result(result, files["default"])
    written = tmp_path / "module_result.npz"
    robustcap.write_result_file(written, robustcap.run_sequence(files["sensors"], weights))
    assert_same_result(robustcap.read_result_file(written), files["default"])
    with np.load(written) as a:
        assert_same_result(SimpleNamespace(**{k: a[k] for k in RESULT_KEYS}), files["default"])


def test_synthesize_matches_cli_synth(files, tmp_path):
    recording = robustcap.synthesize(CLIP, seed=SEED, vision=VISION)
    written = tmp_path / "module_sensors.npz"
    robustcap.write_sensor_file(written, recording)
    with np.load(files["sensors"]) as want, np.load(written) as got:
        assert sorted(got.files) == sorted(want.files)
        for key in want.files:
            assert got[key].dtype == want[key].dtype, key
            assert np.array_equal(got[key], want[key]), key
        # The recording's own arrays are the file's.
        assert np.array_equal(recording.imu_ori, want["imu_ori"])
        assert np.array_equal(recording.gt_pose, want["gt_pose"])
        assert np.array_equal(recording.extra["cam_K"], want["cam_K"])
    # read_sensor_file reads the module's file back as the CLI's.
    back = robustcap.read_sensor_file(written)
    assert np.array_equal(back.kp2d, recording.kp2d) and back.first_frame == recording.first_frame


def test_load_motion_bvh_and_amass():
    bvh = robustcap.load_motion(CLIP)
    assert bvh.local_rotations.shape == (len(bvh), 24, 3, 3) and bvh.root_positions.shape == (len(bvh), 3)
    assert bvh.local_rotations.dtype == np.float32 and abs(bvh.fps - 120.0) < 0.01
    R = bvh.local_rotations.astype(np.float64)
    assert np.abs(R @ np.swapaxes(R, -1, -2) - np.eye(3)).max() < 1e-4
    amass = robustcap.load_motion(AMASS)
    assert len(amass) > 0 and amass.local_rotations.shape[1:] == (24, 3, 3) and amass.fps > 0
    half = robustcap.resample_motion(bvh, 60.0)
    assert abs(half.fps - 60.0) < 1e-9 and abs(len(half) - len(bvh) / 2) <= 1


def test_inputs_are_not_copied():
    walk = robustcap.synthesize(robustcap.walking_motion(frames=30), seed=1)
    imu_ori = np.ascontiguousarray(walk.imu_ori)
    recording = robustcap.SensorRecording(imu_ori, walk.imu_acc, walk.kp2d)
    assert recording.imu_ori is imu_ori  # float32 C-contiguous: kept, not copied
    as_f64 = robustcap.SensorRecording(walk.imu_ori.astype(np.float64), walk.imu_acc, walk.kp2d)
    assert as_f64.imu_ori.dtype == np.float32  # converted once
    result = robustcap.run_sequence(recording)
    assert result.pose.flags.c_contiguous and result.pose.dtype == np.float32
    assert result.regime.dtype == np.uint8 and len(result) == 30


# --- errors ---------------------------------------------------------------------------------


def test_error_is_a_value_error_with_a_kind():
    assert issubclass(robustcap.Error, ValueError)
    with pytest.raises(robustcap.Error) as info:
        robustcap.read_sensor_file("/nonexistent/sensors.npz")
    assert info.value.kind == "io"
    assert "/nonexistent/sensors.npz" in str(info.value)


def test_bad_files_raise_error_naming_the_file(files, tmp_path):
    truncated = tmp_path / "truncated_sensors.npz"
    truncated.write_bytes(files["sensors"].read_bytes()[:300])
    bad_bvh = tmp_path / "not_a_motion.bvh"
    bad_bvh.write_text("garbage\n")
    cases = [
        (robustcap.read_sensor_file, truncated, "format"),
        (robustcap.run_sequence, truncated, "format"),
        (robustcap.read_sensor_file, NOT_A_SENSOR_FILE, "missing"),
        (robustcap.read_result_file, files["sensors"], "missing"),
        (robustcap.Weights, files["sensors"], "unsupported"),
        (robustcap.Weights, tmp_path / "missing.safetensors", "io"),
        (robustcap.load_motion, bad_bvh, "format"),
    ]
    for function, path, kind in cases:
        with pytest.raises(robustcap.Error) as info:
            function(path)
        assert info.value.kind == kind, (function.__name__, path, str(info.value))
        assert path.name in str(info.value), (function.__name__, str(info.value))
    # What the CLI prints for the same file is the same message.
    done = subprocess.run([str(CLI), "run", str(truncated), "-o", str(tmp_path / "x.npz")], capture_output=True, text=True)
    assert done.returncode == 2
    with pytest.raises(robustcap.Error) as info:
        robustcap.read_sensor_file(truncated)
    assert str(info.value) in done.stderr


def test_wrong_shapes_raise_clear_errors():
    walk = robustcap.synthesize(robustcap.walking_motion(frames=20), seed=2)
    ori, acc, kp = walk.imu_ori, walk.imu_acc, walk.kp2d
    cases = [
        ((ori[:, :5], acc, kp), "imu_ori: expected [T,6,3,3], got [20,5,3,3]"),
        ((ori[0], acc, kp), "imu_ori: expected [T,6,3,3], got [6,3,3]"),
        ((ori, acc[:10], kp), "imu_acc: expected [20,6,3], got [10,6,3]"),
        ((ori, acc, kp[:, :17]), "kp2d: expected [20,33,3], got [20,17,3]"),
        ((ori, acc, kp[..., :2]), "kp2d: expected [20,33,3], got [20,33,2]"),
    ]
    for args, message in cases:
        with pytest.raises(robustcap.Error, match=message.replace("[", r"\[").replace("]", r"\]")) as info:
            robustcap.SensorRecording(*args)
        assert info.value.kind == "shape"
    with pytest.raises(robustcap.Error, match=r"imu_ori: expected \[6,3,3\], got \[5,3,3\]"):
        robustcap.Estimator().step(ori[0, :5], acc[0], kp[0])
    with pytest.raises(robustcap.Error, match=r"gravity: expected \[3\], got \[2\]"):
        robustcap.Estimator().set_gravity(np.array([0.0, 1.0]))
    with pytest.raises(robustcap.Error, match="expected an array of numbers") as info:
        robustcap.SensorRecording("abc", acc, kp)
    assert info.value.kind == "dtype"
    with pytest.raises(TypeError, match="motion: expected a Motion or the path"):
        robustcap.synthesize(42)


def test_bad_values_raise_errors_naming_the_frame():
    walk = robustcap.synthesize(robustcap.walking_motion(frames=20), seed=3)
    kp = walk.kp2d.copy()
    kp[5, 3, 2] = 2.0
    with pytest.raises(robustcap.Error, match=r"frame 5: .*confidence in \[0,1\], got 2") as info:
        robustcap.run_sequence(robustcap.SensorRecording(walk.imu_ori, walk.imu_acc, kp, source="probe"))
    assert info.value.kind == "value" and str(info.value).startswith("probe: ")
    with pytest.raises(robustcap.Error, match="expected a rotation") as info:
        robustcap.Estimator().step(np.zeros((6, 3, 3), np.float32), walk.imu_acc[0], walk.kp2d[0])
    at_30 = robustcap.SensorRecording(walk.imu_ori, walk.imu_acc, walk.kp2d, fps=30)
    with pytest.raises(robustcap.Error, match="fps: expected 60") as info:
        robustcap.run_sequence(at_30)
    assert info.value.kind == "unsupported"
    with pytest.raises(robustcap.Error, match="no option 'bogus'"):
        robustcap.EstimatorOptions(bogus=1)
    with pytest.raises(robustcap.Error, match="conf_hi") as info:
        robustcap.Estimator(options=robustcap.EstimatorOptions(conf_lo=0.95))
    assert info.value.kind == "usage"
