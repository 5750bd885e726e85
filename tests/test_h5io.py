"""Reading dataset files: the layout checked from the metadata before anything is read, and
the content hash recomputed wherever a dataset is scored, verified, summarised or trained on,
so that an edited file is refused in one line by every command."""

from __future__ import annotations

import shutil

import h5py
import numpy as np
import pytest
from click.testing import CliRunner

from grasp_bench.cli import main
from grasp_bench.data.dataset import GraspDataset
from grasp_bench.data.h5io import content_hash, read, verified
from grasp_bench.errors import SchemaError


@pytest.fixture()
def changed(tiny_dataset, tmp_path):
    """The tiny dataset with one value of clouds/points changed and its hash kept."""
    path, _ = tiny_dataset
    bad = tmp_path / "changed.h5"
    shutil.copy(path, bad)
    with h5py.File(bad, "r+") as f:
        f["clouds/points"][3, 7, 1] += np.float32(1e-4)
    return bad


def test_a_changed_array_is_refused_where_the_hash_is_checked(changed):
    arrays, attrs = read(changed)  # a plain read trusts the recorded hash
    assert content_hash(arrays) != attrs["content_hash"]
    with pytest.raises(SchemaError, match="do not match its content_hash"):
        read(changed, verify=True)
    with pytest.raises(SchemaError, match="do not match its content_hash"):
        GraspDataset(changed, "train")


def test_verified_checks_a_file_once_and_again_when_it_changes(tiny_dataset, tmp_path):
    path = tmp_path / "copy.h5"
    shutil.copy(tiny_dataset[0], path)
    assert verified(path) == read(path)[1]["content_hash"]
    with h5py.File(path, "r+") as f:
        f["clouds/centre"][0, 0] += np.float32(1e-3)
    with pytest.raises(SchemaError):
        verified(path)


@pytest.mark.parametrize("command", ["score", "verify", "info", "reference", "baseline"])
def test_every_command_refuses_a_changed_dataset_in_one_line(changed, tiny_dataset, tmp_path,
                                                             command):
    from grasp_bench.scoring.references import oracle_predictions

    args = {
        "score": ["score", str(oracle_predictions(tiny_dataset[0], "test", tmp_path / "o.h5")),
                  "--dataset", str(changed), "--no-physics"],
        "verify": ["verify", str(changed), "--samples", "2"],
        "info": ["info", str(changed)],
        "reference": ["reference", "oracle", "--dataset", str(changed),
                      "--out", str(tmp_path / "r.h5")],
        "baseline": ["baseline", "graspcaps", "--preset", "tiny", "--dataset", str(changed),
                     "--out-dir", str(tmp_path / "runs")],
    }[command]
    r = CliRunner().invoke(main, args)
    assert r.exit_code == 2, r.output
    assert r.output.startswith("error: ") and r.output.count("\n") == 1, r.output
    assert "content_hash" in r.output
    assert not (tmp_path / "r.h5").exists() and not (tmp_path / "runs").exists()


@pytest.mark.parametrize("kind", ["unknown_root_group", "soft_link_field", "external_group",
                                  "scalar_field", "group_for_field", "attribute_array",
                                  "files_as_dataset", "files_linked", "files_index_past_end",
                                  "files_index_not_json", "files_extra_member",
                                  "files_wrong_dtype"])
def test_a_dataset_file_of_another_structure_is_refused(tiny_dataset, tmp_path, kind):
    bad = tmp_path / "bad.h5"
    shutil.copy(tiny_dataset[0], bad)
    with h5py.File(bad, "r+") as f:
        if kind == "unknown_root_group":
            f.create_group("notes")
        elif kind == "soft_link_field":
            del f["clouds/centre"]
            f["clouds/centre"] = h5py.SoftLink("/grasps/position")
        elif kind == "external_group":
            del f["objects"]
            f["objects"] = h5py.ExternalLink(str(tiny_dataset[0]), "/objects")
        elif kind == "scalar_field":
            del f["clouds/centre"]
            f["clouds/centre"] = np.float32(0)
        elif kind == "group_for_field":
            del f["clouds/centre"]
            f.create_group("clouds/centre")
        elif kind == "files_as_dataset":
            del f["catalogue"]
            f["catalogue"] = np.zeros(3, np.uint8)
        elif kind == "files_linked":
            del f["catalogue"]
            f["catalogue"] = h5py.ExternalLink(str(tiny_dataset[0]), "/catalogue")
        elif kind == "files_index_past_end":
            f["catalogue"].attrs["index"] = '[["manifest.json", 0, 999999999]]'
        elif kind == "files_index_not_json":
            f["catalogue"].attrs["index"] = "manifest.json"
        elif kind == "files_extra_member":
            f["catalogue/notes"] = np.zeros(2)
        elif kind == "files_wrong_dtype":
            del f["catalogue/bytes"]
            f["catalogue/bytes"] = np.zeros(4, np.float32)
        else:
            f.attrs["dataset_name"] = np.array([b"a", b"b"])
    with pytest.raises(SchemaError):
        read(bad)
    r = CliRunner().invoke(main, ["info", str(bad)])
    assert r.exit_code == 2 and r.output.startswith("error: ") and r.output.count("\n") == 1, (
        kind, r.output)


def test_a_dataset_carries_the_catalogue_files_of_its_objects(tiny_dataset):
    """What score and verify need beyond the arrays, checked against the manifest."""
    import hashlib
    import json

    from grasp_bench.data.h5io import read_files
    from grasp_bench.objects.catalogue import Catalogue

    arrays, attrs = read(tiny_dataset[0])
    files = read_files(tiny_dataset[0])
    manifest = files.pop("manifest.json")
    assert hashlib.sha256(manifest).hexdigest() == attrs["catalogue_manifest_sha256"]
    rows = {o["name"]: o for o in json.loads(manifest)["objects"]}
    names = arrays["objects"]["name"].astype(str)
    assert len(files) == 2 * len(names) and len(names) < len(rows)  # its objects only
    for n in names:
        assert hashlib.sha256(files[f"meshes/{n}.ply"]).hexdigest() == rows[n]["sha256"]
        assert (hashlib.sha256(files[f"collision/{n}.obj"]).hexdigest()
                == rows[n]["collision_sha256"])
    assert Catalogue.load(None).entry(names[0]).sha256 == rows[names[0]]["sha256"]
