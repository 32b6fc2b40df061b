"""The precedence of the parameters, without Click (mirrorkit.config): per key, an option given > the
config file > a profile (``--limits franka``) > the default, for ``upsample`` (:func:`load_upsample`)
and ``verify-limits``/``render`` (:func:`load_verify`); and the type and range errors of the keys,
whichever way a value comes."""

from __future__ import annotations

import itertools
from pathlib import Path
from typing import Any

import pytest
from conftest import FIXTURES

from mirrorkit.config import CheckParams, RobotSpec, VerifyConfig, load_upsample, load_verify
from mirrorkit.core.errors import ConfigError
from mirrorkit.core.limit_profiles import FRANKA_CARTESIAN_LIMITS
from mirrorkit.motion.ik import IKParams
from mirrorkit.motion.retarget import Calibration
from mirrorkit.robot.dynamics import ImpedanceParams
from mirrorkit.upsampling.params import UpsampleParams

LAYERS = ("profile", "file", "option")


def _toml(tables: dict[str, dict[str, Any]]) -> str:
    def value(v: Any) -> str:
        if isinstance(v, bool):
            return "true" if v else "false"
        if isinstance(v, str):
            return f'"{v}"'
        return repr(v)

    return "".join(
        f"[{name}]\n" + "".join(f"{k} = {value(v)}\n" for k, v in keys.items())
        for name, keys in tables.items()
    )


def _file(tmp_path: Path, tables: dict[str, dict[str, Any]]) -> Path:
    path = tmp_path / "c.toml"
    path.write_text(_toml(tables), encoding="utf-8")
    return path


# --- defaults ---------------------------------------------------------------------------------------


def test_without_a_file_or_options_every_parameter_is_its_default() -> None:
    assert load_upsample(None) == UpsampleParams()
    assert load_verify(None) == VerifyConfig(
        UpsampleParams(), Calibration(), RobotSpec(), {}, IKParams(), ImpedanceParams(), CheckParams()
    )


def test_an_empty_file_is_the_defaults(tmp_path: Path) -> None:
    path = _file(tmp_path, {})
    assert load_upsample(path) == UpsampleParams()
    assert load_verify(path) == load_verify(None)


def test_an_option_of_none_counts_as_not_given(tmp_path: Path) -> None:
    path = _file(tmp_path, {"upsample": {"v_max_m_s": 0.5}, "retarget": {"scale": 0.4}})
    assert load_upsample(path, {"v_max_m_s": None}).v_max_m_s == 0.5
    config = load_verify(path, {"upsample": {"v_max_m_s": None}, "retarget": {"scale": None}})
    assert (config.upsample.v_max_m_s, config.calibration.scale) == (0.5, 0.4)


# --- the ladder, layer by layer, per key -----------------------------------------------------------

# (key, default, profile's value or None when the profile has none, file's value, option's value)
UPSAMPLE_KEYS = [
    ("v_max_m_s", 1.0, FRANKA_CARTESIAN_LIMITS["v_max_m_s"], 0.5, 0.3),
    ("omega_max_rad_s", 2.0, FRANKA_CARTESIAN_LIMITS["omega_max_rad_s"], 1.0, 0.7),
    ("a_max_m_s2", None, FRANKA_CARTESIAN_LIMITS["a_max_m_s2"], 1.5, 4.0),
    ("alpha_max_rad_s2", None, FRANKA_CARTESIAN_LIMITS["alpha_max_rad_s2"], 3.0, 6.0),
    ("rate_hz", 1000, None, 500, 250),
    ("method", "filtered-slerp", None, "slerp", "filter"),
    ("sync", True, None, False, True),
    ("max_gap_s", 300.0, None, 10.0, 2.0),
    ("max_duration_s", None, None, 5.0, 1.5),
]


def _expected(layers: tuple[str, ...], default: Any, profile: Any, file: Any, option: Any) -> Any:
    """The value of the highest layer present that has the key."""
    value = default
    for layer, v in zip(LAYERS, (profile, file, option), strict=True):
        if layer in layers and v is not None:
            value = v
    return value


SUBSETS = [s for n in range(len(LAYERS) + 1) for s in itertools.combinations(LAYERS, n)]


@pytest.mark.parametrize("layers", SUBSETS, ids=lambda s: "+".join(s) or "default")
@pytest.mark.parametrize(("key", "default", "profile", "file", "option"), UPSAMPLE_KEYS, ids=lambda v: str(v))
def test_upsample_option_over_file_over_profile_over_default(
    tmp_path: Path, layers: tuple[str, ...], key: str, default: Any, profile: Any, file: Any, option: Any
) -> None:
    path = _file(tmp_path, {"upsample": {key: file}}) if "file" in layers else None
    overrides = {key: option} if "option" in layers else {}
    name = "franka" if "profile" in layers else None
    want = _expected(layers, default, profile, file, option)
    assert getattr(load_upsample(path, overrides, profile=name), key) == want
    # verify-limits and render read the same table the same way.
    verify = load_verify(path, {"upsample": overrides}, profile=name)
    assert getattr(verify.upsample, key) == want


# (table, attribute of VerifyConfig, key, default, file's value, option's value)
VERIFY_KEYS = [
    ("retarget", "calibration", "scale", 1.0, 0.4, 0.25),
    ("retarget", "calibration", "mirror", False, True, False),
    ("retarget", "calibration", "up", "z", "y", "z"),
    ("retarget", "calibration", "time_scale", 1.0, 2.0, 3.0),
    ("robot", "robot", "name", "panda", "ur5", "xarm7"),
    ("robot", "robot", "ee_frame", None, "panda_hand", "panda_link8"),
    ("robot", "robot", "home", None, "ready", (0.0, -0.5, 0.0, -2.0, 0.0, 1.5, 0.8)),
    ("ik", "ik", "iterations", 2, 3, 4),
    ("dynamics", "impedance", "damping_ratio", ImpedanceParams().damping_ratio, 0.9, 0.8),
    ("checks", "checks", "tracking_error_mm", 10.0, 20.0, 30.0),
]


@pytest.mark.parametrize(
    "layers", [s for s in SUBSETS if "profile" not in s], ids=lambda s: "+".join(s) or "default"
)
@pytest.mark.parametrize(
    ("table", "attr", "key", "default", "file", "option"), VERIFY_KEYS, ids=lambda v: str(v)
)
def test_verify_option_over_file_over_default(
    tmp_path: Path,
    layers: tuple[str, ...],
    table: str,
    attr: str,
    key: str,
    default: Any,
    file: Any,
    option: Any,
) -> None:
    path = _file(tmp_path, {table: {key: file}}) if "file" in layers else None
    overrides = {table: {key: option}} if "option" in layers else {}
    got = getattr(getattr(load_verify(path, overrides), attr), key)
    assert got == _expected(layers, default, None, file, option)


def test_precedence_is_per_key_not_per_table(tmp_path: Path) -> None:
    path = _file(
        tmp_path,
        {"upsample": {"v_max_m_s": 0.5, "rate_hz": 500}, "retarget": {"scale": 0.4, "mirror": True}},
    )
    params = load_upsample(path, {"omega_max_rad_s": 0.7}, profile="franka")
    # The option's key, the file's keys, the profile's keys the file leaves, the defaults of the rest.
    assert (params.omega_max_rad_s, params.v_max_m_s, params.rate_hz) == (0.7, 0.5, 500)
    assert (params.a_max_m_s2, params.alpha_max_rad_s2) == (13.0, 25.0)
    assert params.method == "filtered-slerp"
    config = load_verify(path, {"retarget": {"scale": 0.25}})
    assert (config.calibration.scale, config.calibration.mirror, config.calibration.up) == (0.25, True, "z")


def test_the_profile_is_the_arms_limits_profile_over_the_file(tmp_path: Path) -> None:
    path = _file(tmp_path, {"robot": {"limits_profile": "urdf"}})
    assert load_verify(path).robot.limits_profile == "urdf"
    assert load_verify(path, profile="franka").robot.limits_profile == "franka"
    assert load_verify(None).robot.limits_profile is None
    # The file's limits_profile is the arm's joint limits only: the up-sampler keeps its defaults.
    franka_file = _file(tmp_path, {"robot": {"limits_profile": "franka"}})
    assert load_verify(franka_file).upsample == UpsampleParams()


def test_the_limits_table_is_echoed_as_given(tmp_path: Path) -> None:
    path = _file(tmp_path, {"limits": {"dq_max": [1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0], "tau_max": 50.0}})
    config = load_verify(path, {"limits": {"tau_max": 40.0}})
    assert config.limit_overrides == {"dq_max": (1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0), "tau_max": 40.0}


@pytest.mark.parametrize(
    ("file", "option", "orientation"),
    [
        ({}, {"rotation_scale": 0.5}, "scaled"),  # a rotation scale alone implies scaled
        ({"orientation": "yaw"}, {"rotation_scale": 0.5}, "yaw"),  # the file's orientation stays
        (
            {"orientation": "scaled"},
            {"rotation_scale": 0.5, "orientation": "yaw"},
            "yaw",
        ),  # the option's wins
    ],
)
def test_a_rotation_scale_option_implies_a_scaled_orientation(
    tmp_path: Path, file: dict[str, Any], option: dict[str, Any], orientation: str
) -> None:
    path = _file(tmp_path, {"retarget": file})
    calibration = load_verify(path, {"retarget": option}).calibration
    assert (calibration.orientation, calibration.rotation_scale) == (orientation, 0.5)


def test_only_an_option_implies_the_orientation(tmp_path: Path) -> None:
    # In the file, a rotation scale needs its orientation written beside it.
    path = _file(tmp_path, {"retarget": {"rotation_scale": 0.5}})
    with pytest.raises(ConfigError, match=r"\[retarget\] rotation_scale = 0.5 needs orientation"):
        load_verify(path)
    with pytest.raises(ConfigError, match=r"rotation_scale = 0.5 needs orientation"):
        load_verify(None, {"retarget": {"rotation_scale": 0.5, "orientation": "full"}})


def test_the_demo_file_gives_what_it_says() -> None:
    config = load_verify(FIXTURES / "demo.toml")
    assert (config.upsample.omega_max_rad_s, config.upsample.a_max_m_s2) == (1.0, 1.5)
    assert config.calibration.q_base_tracker == (0.0, 0.0, 0.0, 1.0)
    assert (config.calibration.mirror, config.calibration.scale, config.robot.name) == (True, 0.4, "panda")


# --- type and range errors -------------------------------------------------------------------------

# The hardening's ladder of bad keys (tests/cli/test_hardening.py runs it through the command line).
BAD_FILES = [
    (
        "[checks]\ntracking_error_mm = nan\n",
        "[checks] tracking_error_mm must be a number from 1e-06 to 1e+06 [mm]",
    ),
    ("[checks]\ntracking_error_mm = inf\n", "[checks] tracking_error_mm must be a number"),
    ('[checks]\ntracking_error_mm = "x"\n', "got 'x'"),
    ('[limits]\ndq_max = "x"\n', "[limits] dq_max must be a number or a list of numbers"),
    ("[limits]\ndq_max = {a = 1}\n", "[limits] dq_max must be"),
    ("[limits]\ndq_max = [1.0, nan]\n", "[limits] dq_max must be"),
    ("[robot]\nname = 5\n", "[robot] name must be a name, got 5"),
    ('[robot]\nlimits_profile = "kuka"\n', "[robot] limits_profile must be one of urdf, franka"),
    ("[render]\ncolour = 1\n", "unknown key 'colour' in [render]"),
    ("[render]\nrate_3d_hz = 1e-300\n", "[render] rate_3d_hz must be a number from 0.01"),
    ("[ik]\niterations = 1e9\n", "[ik] iterations must be a whole number from 1 to 50"),
    ("[ik]\niterations = 1000000000\n", "[ik] iterations must be a whole number from 1 to 50"),
    ("[dynamics]\nsubsteps = 100000000\n", "[dynamics] substeps must be a whole number from 1 to 100"),
    ("[upsample]\nrate_hz = 0\n", "[upsample] rate_hz must be a whole number from 1"),
    ("[upsample]\nrate_hz = 300\n", "[upsample] rate_hz must be a positive integer that divides 1e9"),
    ("[upsample]\nD = 1.0\n", "[upsample] D = 1.0 is below √(4·K·τ) = 40"),
    ("[retarget]\np_base_tracker = [0, 0]\n", "[retarget] p_base_tracker must be a list of 3 numbers"),
    ("[colours]\nx = 1\n", "unknown section [colours]"),
    ("upsample = 1\n", "upsample must be a [table]"),
    ("x = " + "[" * 5000 + "]" * 5000 + "\n", "not valid TOML"),
]


@pytest.mark.parametrize("load", [load_upsample, load_verify], ids=["upsample", "verify"])
@pytest.mark.parametrize(("toml", "words"), BAD_FILES, ids=lambda v: v[:30])
def test_every_key_of_the_file_is_checked_by_both_loaders(
    tmp_path: Path, load: Any, toml: str, words: str
) -> None:
    path = tmp_path / "c.toml"
    path.write_text(toml, encoding="utf-8")
    with pytest.raises(ConfigError) as info:
        load(path)
    assert info.value.path == str(path)
    assert words in info.value.what, info.value.one_line()
    assert info.value.exit_code == 3


@pytest.mark.parametrize(
    ("overrides", "line"),
    [
        ({"v_max_m_s": 1e-300}, "v_max_m_s must be a number from 1e-06 to 1000 [m/s], got 1e-300"),
        (
            {"omega_max_rad_s": float("nan")},
            "omega_max_rad_s must be a number from 1e-06 to 1000 [rad/s], got nan",
        ),
        ({"rate_hz": 2_000_000}, "rate_hz must be a whole number from 1 to 100000 [Hz], got 2000000"),
        ({"rate_hz": 2.5}, "rate_hz must be a whole number from 1 to 100000 [Hz], got 2.5"),
        ({"method": "cubic"}, "method must be one of filtered-slerp, slerp, filter, got 'cubic'"),
        ({"sync": "yes"}, "sync must be true or false, got 'yes'"),
        ({"smoothing": 1.0}, "unknown key 'smoothing' in [upsample]; known keys: D, K, a_max_m_s2"),
    ],
)
def test_an_option_out_of_range_is_named_without_the_file(
    tmp_path: Path, overrides: dict[str, Any], line: str
) -> None:
    # The file is fine and holds other keys: the option's value is at fault, so no file is named.
    path = _file(tmp_path, {"upsample": {"v_max_m_s": 0.5}, "checks": {"tracking_error_mm": 20.0}})
    for load in (
        lambda: load_upsample(path, overrides),
        lambda: load_verify(path, {"upsample": overrides}),
    ):
        with pytest.raises(ConfigError) as info:
            load()
        assert info.value.path is None
        assert info.value.one_line().startswith(line), info.value.one_line()


def test_an_option_over_a_bad_file_value_still_fails_on_the_file(tmp_path: Path) -> None:
    # The file is checked whole before any option replaces a key of it.
    path = _file(tmp_path, {"upsample": {"v_max_m_s": -1.0}})
    with pytest.raises(ConfigError, match=r"\[upsample\] v_max_m_s must be a number"):
        load_upsample(path, {"v_max_m_s": 0.5})


@pytest.mark.parametrize(
    ("overrides", "words"),
    [
        ({"retarget": {"scale": 0.0}}, "scale must be a number from"),
        ({"retarget": {"up": "x"}}, "up must be one of z, y, got 'x'"),
        ({"robot": {"name": ""}}, "name must be a name, got ''"),
        ({"ik": {"iterations": 0}}, "iterations must be a whole number from 1 to 50"),
        ({"limits": {"dq_max": [1.0, -1.0]}}, "dq_max must be a number or a list of numbers"),
    ],
)
def test_a_verify_option_out_of_range_is_named(overrides: dict[str, Any], words: str) -> None:
    with pytest.raises(ConfigError) as info:
        load_verify(None, overrides)
    assert words in info.value.what, info.value.one_line()


def test_an_unknown_profile_is_a_config_error() -> None:
    with pytest.raises(ConfigError, match="unknown profile 'kuka'; known profiles: franka"):
        load_upsample(None, profile="kuka")
    with pytest.raises(ConfigError, match="unknown profile 'kuka'"):
        load_verify(None, profile="kuka")


def test_overrides_of_an_unknown_table_break_the_contract() -> None:
    with pytest.raises(ValueError, match="unknown tables"):
        load_verify(None, {"upsampling": {"v_max_m_s": 0.5}})


def test_a_missing_file_is_a_config_error(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match="cannot read config: No such file or directory"):
        load_upsample(tmp_path / "none.toml")


def test_the_table_of_keys_in_docs_cli_md_is_the_one_made_from_keys() -> None:
    """docs/cli.md's "Config keys" is generated from config.KEYS (python tools/cli_keys.py)."""
    import importlib.util

    from mirrorkit.config import KEYS
    from mirrorkit.config.text import keys_markdown

    doc = (Path(__file__).resolve().parents[2] / "docs" / "cli.md").read_text(encoding="utf-8")
    assert keys_markdown() in doc
    spec = importlib.util.spec_from_file_location(
        "cli_keys", Path(__file__).resolve().parents[2] / "tools" / "cli_keys.py"
    )
    assert spec is not None and spec.loader is not None
    tool = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(tool)
    assert tool.rewritten(doc) == doc
    assert sum(len(keys) for keys in KEYS.values()) == keys_markdown().count("\n") - 2
    assert all(spec.help for keys in KEYS.values() for spec in keys.values())


def test_every_key_has_a_default_of_its_dataclass_within_its_range() -> None:
    from mirrorkit.config import KEYS, check_value, default

    for table, keys in KEYS.items():
        for key in keys:
            value = default(table, key)
            if table != "limits":
                check_value(table, key, value)  # the default passes its own check
    from mirrorkit.reporting.rerun_layout import DEFAULT_RATE_3D_HZ

    assert default("render", "rate_3d_hz") == DEFAULT_RATE_3D_HZ


def test_the_python_api_goes_through_the_same_check_as_set() -> None:
    import mirrorkit
    from mirrorkit.config.text import parse_set

    with pytest.raises(ConfigError, match=r"max_gap_s must be a number from 0\.001"):
        mirrorkit.load_config(max_gap_s=-1.0)
    with pytest.raises(ConfigError, match=r"max_gap_s must be a number from 0\.001"):
        parse_set(["upsample.max_gap_s=-1"])
    assert parse_set(["upsample.max_gap_s=0.2", "ik.torque_limits=true", "upsample.method=slerp"]) == {
        "upsample": {"max_gap_s": 0.2, "method": "slerp"},
        "ik": {"torque_limits": True},
    }
