"""The scoring harness: one Evaluator that checks a ``predictions.h5`` against its layout and
the dataset split (scoring/validate.py), then scores every cloud of the split. Never imports
torch.

What is measured, and what each number stands beside (scoring/metrics.py):

- classification accuracy, per class, the confusion matrix;
- at the points a grasp was annealed on, the thesis' fitness accuracy 1 - |y - y^|, beside
  the best constant's accuracy on the same points and the skill 1 - MAE / MAE(constant), and
  the ROC AUC of the predicted fitness for grasps at or above the labeller's threshold
  against those below (a ranking a constant
  cannot win: 0.5);
- at the kept grasps' points, the symmetric rotation error, beside the error of the best
  single rotation for the whole split and the skill against it;
- of each cloud's top (rank 0) grasp: collision-free with the true mesh and the table;
  whether the dataset's own fitness would keep it (label agreement: agreeing with the
  labeller, not grasping); and in physics, on the true object in its true pose, the nominal
  success (one execution at the pose) and the robust success (the fraction held over K
  executions under a seeded execution error, the same errors for every file scored on this
  dataset, so two files are compared on equal terms);
- precision of the top-k ranked grasps in physics (nominal executions; a missing rank counts
  as a failure).

Every cloud of the split counts in every denominator it can: physics needs only the true
mesh, so every cloud is executed; a cloud without labels has no fitness or rotation terms.
A file that leaves out an optional set of fields (schema.PREDICTION_OPTIONAL: a model that
outputs grasps only, or does not classify) is scored on what it gives; the metrics of the
rest are not given (None), never computed from invented answers.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from grasp_bench.classes import CLASSES
from grasp_bench.data.h5io import config_of, read
from grasp_bench.errors import GraspBenchError
from grasp_bench.files import file_sha256, json_text
from grasp_bench.scoring import metrics as M
from grasp_bench.scoring.trials import ScoreConfig, execute
from grasp_bench.scoring.validate import validate_predictions

if TYPE_CHECKING:
    from grasp_bench.data.runner import Runner
    from grasp_bench.objects.catalogue import Catalogue

__all__ = ["Evaluator", "ScoreConfig", "score_json", "score_table"]

#: What a file that leaves out an optional set of fields (schema.PREDICTION_OPTIONAL) gets
#: for the metrics that need it: not given, never a guess.
NOT_GIVEN = "not given"

#: The fitness and rotation metrics at the labelled points (None where nothing is measured).
GRASP_TERMS = ("fitness_accuracy", "fitness_constant", "fitness_constant_accuracy",
               "fitness_skill", "fitness_auc", "rotation_error_deg", "rotation_constant_deg",
               "rotation_skill")


def _classification(truth: np.ndarray, guess: np.ndarray | None) -> dict[str, Any]:
    """Accuracy, per-class rates and the confusion matrix of predicted classes ``guess``
    against ``truth`` (n,) int; all None where the file gives no classes."""
    if guess is None:
        return {"classification": None, "classification_per_class": None, "confusion": None}
    k = len(CLASSES)
    confusion = np.zeros((k, k), dtype=int)
    np.add.at(confusion, (truth, guess), 1)
    return {"classification": M.rate(int((truth == guess).sum()), len(truth)),
            "classification_per_class": {
                CLASSES[c]: M.rate(int(confusion[c, c]), int(confusion[c].sum()))
                for c in range(k) if confusion[c].sum()},
            "confusion": confusion.tolist()}


class Evaluator:
    """Scores predictions for one split of one dataset file."""

    expected_input_format = ("predictions.h5 in the layout of docs/SCHEMA.md (schema."
                             "PREDICTION_GROUPS, the class and per-point sets optional): one "
                             "clouds/ row per cloud of the split, grasps/ with exactly one "
                             "rank-0 grasp for every cloud")

    def __init__(self, dataset: str | Path, split: str = "test"):
        self.dataset_path = Path(dataset)
        self.arrays, self.attrs = read(dataset, verify=True)
        self.split = split
        splits = self.arrays["clouds"]["split"].astype(str)
        self.rows = np.flatnonzero(splits == split)
        if len(self.rows) == 0:
            valid = sorted(set(splits.tolist()))
            raise GraspBenchError(f"{dataset}: no clouds in split {split!r}; it has "
                                  f"{', '.join(valid)}")

    def validate(self, path: str | Path) -> tuple[dict[str, Any], dict[str, Any]]:
        """The predictions' arrays and attributes, or a SchemaError saying what is wrong."""
        return validate_predictions(path, self.attrs, self.split, self.rows)

    # ------------------------------------------------------------------ scoring

    def score(self, path: str | Path, *, physics: bool = True,
              catalogue: Catalogue | None = None, cfg: ScoreConfig | None = None,
              runner: Runner | None = None) -> dict[str, Any]:
        """Validate ``path`` and return every metric as a dict (the JSON of ``score``).

        ``given`` says which optional sets of fields the file has (``classes``,
        ``per_point``); the metrics of a set it leaves out are None (not given)."""
        cfg = cfg or ScoreConfig(physics=physics)
        if not physics:
            cfg = ScoreConfig(**{**cfg.__dict__, "physics": False})
        pred, pattrs = self.validate(path)
        cl = pred["clouds"]
        order = np.argsort(cl["cloud_index"])
        rows = cl["cloud_index"][order].astype(int)
        truth = self.arrays["clouds"]["class_id"][rows].astype(int)
        out: dict[str, Any] = {
            "model": str(pattrs["model"]), "dataset": f"{self.attrs['dataset_name']}@"
            f"{self.attrs['dataset_version']}", "dataset_content_hash": self.attrs["content_hash"],
            "split": self.split, "predictions_sha256": file_sha256(path),
            "checkpoint_sha256": pattrs.get("checkpoint_sha256"), "clouds": len(rows),
            "given": {"classes": "predicted_class" in cl, "per_point": "point_fitness" in cl}}
        guess = cl["predicted_class"][order].astype(int) if out["given"]["classes"] else None
        out.update(_classification(truth, guess))
        per_cloud: dict[int, dict[str, Any]] = {
            int(r): {"cloud_index": int(r), "class": CLASSES[int(t)],
                     "correct": None if guess is None else bool(t == guess[j])}
            for j, (r, t) in enumerate(zip(rows, truth, strict=True))}
        out.update(self._grasp_terms(pred, order, per_cloud))
        ranked = self.ranked_grasps(pred, cfg.precision_k)
        top = {r: grasps[0] for r, grasps in ranked.items()}
        collision_free, agree = self._analytic(top)
        for r in rows:
            per_cloud[int(r)].update(collision_free=collision_free[int(r)],
                                     label_agreement=agree[int(r)])
        out["collision_free"] = M.rate(sum(collision_free.values()), len(rows))
        out["label_agreement"] = M.rate(sum(agree.values()), len(rows))
        out["execution"] = {"robust_k": cfg.robust_k, "position_error_m": cfg.position_error,
                            "rotation_error_deg": cfg.rotation_error_deg,
                            "precision_k": cfg.precision_k}
        if cfg.physics:
            results, inputs = execute(self, ranked, cfg, catalogue, runner)
            out.update(inputs)  # the physics the trials read (data/physics_inputs.py)
            for r, res in results.items():
                per_cloud[r].update(res)
            vals = [per_cloud[int(r)] for r in rows]
            out["physics_success"] = M.rate(sum(v["physics"] for v in vals), len(rows))
            out["robust_success"] = M.bootstrap_mean(np.array([v["robust"] for v in vals]))
            out[f"precision_at_{cfg.precision_k}"] = M.bootstrap_mean(
                np.array([v["precision"] for v in vals]))
        else:
            out["physics_success"] = out["robust_success"] = None
            out[f"precision_at_{cfg.precision_k}"] = None
        out["per_class"] = self._per_class(per_cloud, cfg)
        out["per_cloud"] = [per_cloud[int(r)] for r in rows]
        return out

    def trials(self, grasps: dict[int, list[tuple[np.ndarray, np.ndarray, float] | None]],
               cfg: ScoreConfig | None = None, runner: Runner | None = None
               ) -> dict[int, dict[str, Any]]:
        """Execute ranked grasps in physics on any clouds of the dataset, without a predictions
        file: ``grasps`` maps a cloud row (``GraspDataset`` items' ``index``, any split: a
        validation set drawn from train, say) to its grasps best first, each (position (3,),
        quaternion (4,) w x y z, width) as ``ranked_grasps`` gives them, the first not None.
        Returns per row what ``score``'s per-cloud entries hold: ``physics`` (the top grasp at
        its pose), ``robust`` (under ``cfg``'s execution error) and ``precision`` (the ranks
        executed once each), with the scorer's seeds, so the same grasps give the same result."""
        n = len(self.arrays["clouds"]["split"])
        bad = [r for r, g in grasps.items() if not 0 <= int(r) < n or not g or g[0] is None]
        if bad:
            raise GraspBenchError(f"trials: cloud row {bad[0]} is not a row of {self.dataset_path} "
                                  f"(0..{n - 1}) with a top grasp; pass rows with their grasps")
        return execute(self, {int(r): list(g) for r, g in grasps.items()}, cfg or ScoreConfig(),
                       None, runner)[0]

    def _per_class(self, per_cloud: dict[int, dict[str, Any]], cfg: ScoreConfig
                   ) -> dict[str, Any]:
        out: dict[str, Any] = {}
        for c in CLASSES:
            mine = [v for v in per_cloud.values() if v["class"] == c]
            if not mine:
                continue
            row: dict[str, Any] = {
                "clouds": len(mine),
                "collision_free": M.rate(sum(v["collision_free"] for v in mine), len(mine))}
            if cfg.physics:
                row["physics"] = M.rate(sum(v["physics"] for v in mine), len(mine))
                row["robust"] = M.bootstrap_mean(np.array([v["robust"] for v in mine]))
            out[c] = row
        return out

    def label_config(self) -> Any:
        """The labeller settings (annealing.AnnealConfig) the dataset was made with."""
        from grasp_bench.config import from_dict
        from grasp_bench.labelling.annealing import AnnealConfig

        return from_dict(AnnealConfig, config_of(self.attrs)["label"])

    def _grasp_terms(self, pred: dict[str, Any], order: np.ndarray,
                     per_cloud: dict[int, dict[str, Any]]) -> dict[str, Any]:
        """Fitness and rotation metrics at the labelled points, with their references; all
        None (not given, the point counts too) for a file without per-point outputs."""
        cl = pred["clouds"]
        gr = self.arrays["grasps"]
        clouds = self.arrays["clouds"]
        if "point_fitness" not in cl:
            return {**dict.fromkeys(GRASP_TERMS), "fitness_points": None,
                    "rotation_points": None}
        y_true: list[np.ndarray] = []
        y_pred: list[np.ndarray] = []
        q_true: list[np.ndarray] = []
        q_pred: list[np.ndarray] = []
        for j in order:
            r = int(cl["cloud_index"][j])
            s, n = int(clouds["grasp_offset"][r]), int(clouds["grasp_count"][r])
            if n == 0:
                continue
            # One target per point, as data/dataset.py gives it: the point's best-ranked
            # grasp (labels rank before the rest, so it is a label wherever the point has one).
            rank = gr["rank"][s:s + n].astype(np.int64)
            by_rank = np.argsort(rank, kind="stable")
            _, first = np.unique(gr["point_index"][s:s + n][by_rank], return_index=True)
            sel = s + np.sort(by_rank[first])
            p = gr["point_index"][sel].astype(int)
            t, f = gr["fitness"][sel].astype(np.float64), cl["point_fitness"][j][p]
            kept = gr["kept"][sel]
            y_true.append(t)
            y_pred.append(f.astype(np.float64))
            per_cloud[r]["fitness_mae"] = round(float(np.abs(t - f).mean()), 5)
            if kept.any():
                qt = gr["quaternion"][sel][kept].astype(np.float64)
                qp = cl["point_quaternion"][j][p[kept]].astype(np.float64)
                q_true.append(qt)
                q_pred.append(qp)
                per_cloud[r]["rotation_deg"] = round(float(np.degrees(
                    M.symmetric_angle(qp, qt).mean())), 3)
        out: dict[str, Any] = {**dict.fromkeys(GRASP_TERMS), "fitness_points": 0,
                               "rotation_points": 0}
        if y_true:
            t, f = np.concatenate(y_true), np.concatenate(y_pred)
            mae = float(np.abs(t - f).mean())
            c, c_mae = M.best_constant_mae(t)
            sk = M.skill(mae, c_mae)
            # Fitness against the labeller's threshold: kept also holds grasps that physics
            # promoted below it (data/assemble.add_grasps), which no fitness can rank.
            auc = M.roc_auc(f, t >= self.label_config().threshold)
            out.update(fitness_accuracy=round(1 - mae, 4), fitness_points=len(t),
                       fitness_constant=round(c, 4), fitness_constant_accuracy=round(1 - c_mae, 4),
                       fitness_skill=None if sk is None else round(sk, 4),
                       fitness_auc=None if auc is None else round(auc, 4))
        if q_true:
            qt, qp = np.concatenate(q_true), np.concatenate(q_pred)
            err = float(M.symmetric_angle(qp, qt).mean())
            _, c_err = M.best_constant_rotation(qt)
            sk = M.skill(err, c_err)
            out.update(rotation_error_deg=round(float(np.degrees(err)), 2),
                       rotation_points=len(qt),
                       rotation_constant_deg=round(float(np.degrees(c_err)), 2),
                       rotation_skill=None if sk is None else round(sk, 4))
        return out

    def ranked_grasps(self, pred: dict[str, Any], k: int
                       ) -> dict[int, list[tuple[np.ndarray, np.ndarray, float] | None]]:
        """For every cloud, its grasps of rank 0..k-1 as (position, quaternion, width), None
        where the file gives no grasp of that rank."""
        gr = pred["grasps"]
        out: dict[int, list[Any]] = {int(r): [None] * k for r in self.rows}
        for i in np.flatnonzero(gr["rank"] < k):
            out[int(gr["cloud_index"][i])][int(gr["rank"][i])] = (
                gr["position"][i].astype(np.float64), gr["quaternion"][i].astype(np.float64),
                float(gr["width"][i]))
        return out

    def _analytic(self, top: dict[int, Any]) -> tuple[dict[int, bool], dict[int, bool]]:
        """Per cloud: the top grasp free of the true mesh and the table; and free and at or
        above the labeller's threshold under the dataset's own fitness settings."""
        from grasp_bench.labelling.fitness import combine, factors
        from grasp_bench.simulation.collision import CollisionScene
        from grasp_bench.simulation.gripper import world_boxes

        label = self.label_config()
        free: dict[int, bool] = {}
        agree: dict[int, bool] = {}
        for r, (pos, q, w) in top.items():
            v, f = self.true_mesh(r)
            centres, rot, half = world_boxes(pos[None], q[None], np.array([w]), label.gripper)
            hit = bool(CollisionScene(v, f).collide(centres, rot, half).any())
            pts = self.arrays["clouds"]["points"][r].astype(np.float64)
            normals = self.arrays["clouds"]["normals"][r].astype(np.float64)
            # The grasp's fitness on the cloud, as the labeller scores it: centred where it is,
            # on the cloud point nearest its centre (factor 1).
            i = int(np.argmin(((pts - pos) ** 2).sum(axis=1)))
            fit = combine(factors(pts, normals, np.array([i]), q[None], np.array([w]),
                                  label.fitness, label.gripper, position=pos[None]),
                          np.array([hit]), label.fitness)
            free[r] = not hit
            agree[r] = bool(not hit and fit[0] >= label.threshold)
        return free, agree

    def true_mesh(self, r: int) -> tuple[np.ndarray, np.ndarray]:
        """The true mesh of cloud ``r``'s object as it lay: vertices (n, 3) float64 world
        frame, faces (m, 3)."""
        o = self.arrays["objects"]
        k = int(self.arrays["clouds"]["object_id"][r])
        vs, vn = int(o["vertex_offset"][k]), int(o["vertex_count"][k])
        fs, fn = int(o["face_offset"][k]), int(o["face_count"][k])
        if vn == 0:
            raise GraspBenchError("this dataset holds no true meshes (real captures): score "
                                  "with --no-physics; the collision check needs a mesh too")
        pose = self.arrays["clouds"]["object_pose"][r]
        v = self.arrays["mesh_vertices"]["position"][vs:vs + vn].astype(np.float64)
        return v @ pose[:3, :3].T + pose[:3, 3], self.arrays["mesh_faces"]["vertices"][fs:fs + fn]


def score_json(result: dict[str, Any]) -> str:
    """The score as the JSON ``score --json`` prints (per-cloud rows included)."""
    return json_text(result)


def _fmt_rate(rate: dict[str, Any] | None) -> str:
    if rate is None or rate.get("rate") is None:
        return "-"
    lo, hi = rate["ci95"]
    return f"{100 * rate['rate']:.1f} % [{100 * lo:.1f}, {100 * hi:.1f}] (n {rate['n']})"


def _fmt_mean(mean: dict[str, Any] | None) -> str:
    if mean is None or mean.get("mean") is None:
        return "-"
    lo, hi = mean["ci95"]
    return f"{100 * mean['mean']:.1f} % [{100 * lo:.1f}, {100 * hi:.1f}] (n {mean['n']})"


def _num(v: float | None, fmt: str) -> str:
    return "-" if v is None else format(v, fmt)


def score_table(r: dict[str, Any]) -> str:
    """A score as the text ``grasp-bench score`` prints: each metric beside its reference;
    "not given" for the metrics of an optional set of fields the file leaves out."""
    ex = r["execution"]
    k = ex["precision_k"]
    given = {"classes": True, "per_point": True, **r.get("given", {})}
    lines = [f"{r['model']} on {r['dataset']} {r['split']} ({r['clouds']} clouds)"]
    if given["classes"]:
        lines.append(f"  classification        {_fmt_rate(r['classification'])}")
        lines += [f"    {c:<22}{_fmt_rate(rate)}"
                  for c, rate in r["classification_per_class"].items()]
    else:
        lines.append(f"  classification        {NOT_GIVEN} (no class scores)")
    lines += _grasp_lines(r) if given["per_point"] else [
        f"  {name:<22}{NOT_GIVEN} (no per-point outputs)"
        for name in ("fitness accuracy", "rotation error")]
    lines += [
        f"  collision-free        {_fmt_rate(r['collision_free'])} (top grasp, true mesh "
        "and table)",
        f"  label agreement       {_fmt_rate(r['label_agreement'])} (collision-free and "
        "kept by the dataset's fitness)",
        f"  physics success       {_fmt_rate(r['physics_success'])} (top grasp at its pose)",
        f"  robust success        {_fmt_mean(r['robust_success'])} (held over "
        f"{ex['robust_k']} executions, +-{1000 * ex['position_error_m']:.0f} mm, "
        f"+-{ex['rotation_error_deg']:.0f} deg)",
        f"  precision of top {k}    {_fmt_mean(r.get(f'precision_at_{k}'))}",
    ]
    if r["physics_success"] is not None:
        lines.append("  per class             physics / robust")
        for c, row in r["per_class"].items():
            lines.append(f"    {c:<22}{_fmt_rate(row['physics'])} / {_fmt_mean(row['robust'])}")
    return "\n".join(lines)


def _grasp_lines(r: dict[str, Any]) -> list[str]:
    """The table's lines of the fitness and rotation metrics at the labelled points."""
    return [
        f"  fitness accuracy      {_num(r['fitness_accuracy'], '.4f')} (thesis' 1 - |y - y^|, "
        f"{r['fitness_points']} points); best constant {_num(r['fitness_constant'], '.3f')} "
        f"scores {_num(r['fitness_constant_accuracy'], '.4f')}",
        f"  fitness skill         {_num(r['fitness_skill'], '+.4f')} (1 - MAE / MAE of the best "
        f"constant: 1 perfect, <= 0 no better than a constant)",
        f"  fitness ROC AUC       {_num(r['fitness_auc'], '.4f')} (grasps at or above the "
        "labeller's threshold against those below; 0.5 is chance)",
        f"  rotation error        {_num(r['rotation_error_deg'], '.1f')} deg "
        f"({r['rotation_points']} kept grasps); best single rotation "
        f"{_num(r['rotation_constant_deg'], '.1f')} deg",
        f"  rotation skill        {_num(r['rotation_skill'], '+.4f')}",
    ]
