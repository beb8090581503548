"""``hil-bench fly --gcs URL [--gcs-key FILE]`` in real-time mode, without SocketCAN: the
``[gcs]`` section written into each supervisor's config (read back with the supervisor's own
loader and checked as ``supervisor run`` checks it), and the URLs and keys refused, in one
line, before any process starts. The flight itself is ``tests/vcan/test_realtime_gcs_flight.py``.
"""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from hil.bench import Bench, build_formation
from hil.cli.main import main as hil_bench
from hil.groundlink import check_gcs_url, gcs_section
from hil.realtime import RealtimeBench, channels_for, write_run_dir
from hil.scenario import Scenario, load_scenario
from supervisor.cli.cmd_check import check_all
from supervisor.config import load_config
from supervisor.errors import ConfigError
from supervisor.gcs import keys
from supervisor.gcs.settings import DEFAULT_RATES

URL = "udpout:127.0.0.1:14550"


@pytest.fixture
def scenario() -> Scenario:
    return load_scenario("v3_realtime")


@pytest.fixture
def key_file(tmp_path: Path) -> Path:
    path = tmp_path / "fleet.key"
    keys.generate(path)
    return path


def _write(sc: Scenario, run_dir: Path, **gcs: object) -> dict[int, Path]:
    formation = build_formation(sc)
    ids = [d.aircraft_id for d in formation.drones]
    channels = dict(zip(ids, channels_for(len(ids)), strict=True))
    return write_run_dir(sc, formation, run_dir, channels, sc.algorithm,
                         **gcs)  # type: ignore[arg-type]


def test_each_supervisor_config_streams_to_the_url_as_its_own_system(
        scenario: Scenario, tmp_path: Path, key_file: Path) -> None:
    configs = _write(scenario, tmp_path / "run", gcs=URL, gcs_key=key_file)
    assert sorted(configs) == [0, 1, 2]
    for i, path in configs.items():
        gcs = load_config(path).gcs
        assert gcs.enabled and gcs.url == URL
        assert gcs.system_id == i + 1  # as the in-process bench: aircraft id + 1
        assert gcs.key_file == key_file.resolve()
        assert gcs.rates == DEFAULT_RATES
        assert check_all(str(path)) == []  # what `supervisor run` checks, key mode included


def test_without_a_key_the_section_has_none_and_without_a_url_there_is_none(
        scenario: Scenario, tmp_path: Path) -> None:
    for i, path in _write(scenario, tmp_path / "keyless", gcs=URL).items():
        gcs = load_config(path).gcs
        assert gcs.enabled and gcs.system_id == i + 1 and gcs.key_file is None
    for path in _write(scenario, tmp_path / "none").values():
        assert "[gcs]" not in path.read_text()
        assert not load_config(path).gcs.enabled


def test_a_relative_key_file_is_written_absolute(tmp_path: Path,
                                                 monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(tmp_path)
    keys.generate(Path("k.key"))
    assert gcs_section(URL, 4, Path("k.key")) == {
        "enabled": True, "url": URL, "system_id": 5, "key_file": str(tmp_path / "k.key")}


@pytest.mark.parametrize("url", ["udpin:0.0.0.0:14550", "serial:/dev/ttyUSB0:57600"])
def test_a_url_several_links_cannot_share_is_refused_only_for_several(url: str) -> None:
    with pytest.raises(ConfigError, match=r"^--gcs: .* 3 aircraft cannot share") as exc:
        check_gcs_url(url, 3)
    assert "\n" not in str(exc.value) and "udpout:" in str(exc.value)
    check_gcs_url(url, 1)  # one link alone may listen or own the radio
    check_gcs_url(URL, 3)


def test_a_malformed_url_is_the_configs_own_message() -> None:
    with pytest.raises(ConfigError, match=r"^--gcs: 'localhost' is not an IP address"):
        check_gcs_url("udpout:localhost:14550", 3)


@pytest.mark.parametrize("args, says", [
    (["--gcs", "udpin:127.0.0.1:14550"], "--gcs: udpin:127.0.0.1:14550: 3 aircraft cannot "
                                         "share one listening port"),
    (["--gcs", "tcp:127.0.0.1:5760"], "--gcs: 'tcp:127.0.0.1:5760': must be udpout:"),
    (["--gcs-key", "KEY"], "--gcs-key: a signing key needs a ground link"),
    (["--gcs", URL, "--gcs-key", "MISSING"], "--gcs-key: cannot read signing key"),
    (["--gcs", URL, "--gcs-key", "OPEN"], "must be 0600"),
])
@pytest.mark.parametrize("mode", ["realtime", "inprocess"])
def test_the_cli_refuses_in_one_line_before_anything_starts(
        args: list[str], says: str, mode: str, tmp_path: Path, key_file: Path,
        capsys: pytest.CaptureFixture[str]) -> None:
    """Before interfaces are looked for (this machine has none) and before any process or
    aircraft starts; the same in both modes."""
    open_key = tmp_path / "open.key"
    open_key.write_text(key_file.read_text())
    os.chmod(open_key, 0o644)
    paths = {"KEY": str(key_file), "MISSING": str(tmp_path / "nope.key"),
             "OPEN": str(open_key)}
    out = tmp_path / "out"
    rc = hil_bench(["fly", "v3_realtime", "--mode", mode, "--channel-prefix", "nosuchbus",
                    "--no-plots", "-o", str(out), *(paths.get(a, a) for a in args)])
    err = capsys.readouterr().err.strip()
    assert rc == 2
    assert len(err.splitlines()) == 1, err
    assert err.startswith("hil-bench: error: ") and says in err, err
    assert not out.exists()


def test_a_good_url_and_key_reach_the_interface_check(tmp_path: Path, key_file: Path,
                                                      capsys: pytest.CaptureFixture[str]
                                                      ) -> None:
    rc = hil_bench(["fly", "v3_realtime", "--mode", "realtime", "--channel-prefix",
                    "nosuchbus", "--no-plots", "-o", str(tmp_path / "out"), "--gcs", URL,
                    "--gcs-key", str(key_file)])
    assert rc == 2
    assert "SocketCAN interfaces nosuchbus0" in capsys.readouterr().err


def test_the_benches_take_the_url_and_key(scenario: Scenario, key_file: Path,
                                          tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match="cannot share"):
        RealtimeBench(scenario, tmp_path / "rt", gcs="udpin:127.0.0.1:14550")
    with Bench(scenario.with_(fdm="pointmass"), gcs=URL, gcs_key=key_file,
               pace=False) as bench:
        stations = [s.gcs for s in bench.supervisors.values()]
        assert all(st is not None and st.key == keys.load(key_file) for st in stations)
        assert sorted(st.settings.system_id for st in stations if st is not None) == [1, 2, 3]
