"""docs/scenes.md is generated from the schema (``warp_filament.scene_doc.render``) and lists every key
the scene, sweep and map files accept."""
from pathlib import Path

from warp_filament import mapping, scene_doc, sweep
from warp_filament.scene import TOML_KEYS

SCENES_MD = Path(__file__).resolve().parent.parent / "docs" / "scenes.md"


def test_scenes_md_is_generated_from_the_schema():
    assert SCENES_MD.read_text(encoding="utf-8") == scene_doc.render(), (
        "docs/scenes.md is out of date: python -m warp_filament.scene_doc > docs/scenes.md")


def test_every_schema_key_is_documented():
    text = SCENES_MD.read_text(encoding="utf-8")
    keys = [f"{table}.{key}" for table, content in TOML_KEYS.items() for key in content]
    assert [k for k in keys if f"| `{k}` |" not in text] == []
    assert sorted(scene_doc.KEYS) == sorted(keys)          # no entry for a key the schema dropped


def test_sweep_and_map_keys_are_documented():
    text = SCENES_MD.read_text(encoding="utf-8")
    assert {k.split(".", 1)[1] for k in scene_doc.MAP_KEYS} == mapping.MAP_KEYS
    assert all(f"| `{k}` |" in text for k in scene_doc.MAP_KEYS)
    assert f"names: {', '.join(sweep.AXES)}" in text
    for key in ("sweep.runs_per_point", "sweep.batch_runs", "sweep.axes.<name>"):
        assert f"| `{key}` |" in text
