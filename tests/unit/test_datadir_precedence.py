"""Data directory precedence (issue 3): --data-dir > MORPHOFOLD_DATA_DIR > scenario key > default."""

from pathlib import Path

from morphofold.config.loader import load_scenario

SCENARIO = """
[scenario]
name = "dd"
data_dir = "{key}"

[mesh]
file = "tissuefolding/meshes/SinglePrism.mesh"
symmetric_y = false
"""


def _fake_data_dir(root: Path, name: str) -> Path:
    d = root / name / "tissuefolding" / "meshes"
    d.mkdir(parents=True)
    (d / "SinglePrism.mesh").write_text("6\n")  # existence is what the loader checks
    return root / name


def test_environment_overrides_scenario_key_and_explicit_overrides_both(tmp_path, monkeypatch):
    key_dir = _fake_data_dir(tmp_path, "from_key")
    env_dir = _fake_data_dir(tmp_path, "from_env")
    cli_dir = _fake_data_dir(tmp_path, "from_cli")
    path = tmp_path / "s.toml"
    path.write_text(SCENARIO.format(key=key_dir))
    monkeypatch.delenv("MORPHOFOLD_DATA_DIR", raising=False)
    assert Path(load_scenario(path).scenario.data_dir) == key_dir.resolve()
    monkeypatch.setenv("MORPHOFOLD_DATA_DIR", str(env_dir))
    assert Path(load_scenario(path).scenario.data_dir) == env_dir.resolve()
    assert Path(load_scenario(path, data_dir=cli_dir).scenario.data_dir) == cli_dir.resolve()
