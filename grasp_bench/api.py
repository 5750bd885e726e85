"""The declared public API of grasp_bench: what a model needs to learn from a dataset file,
answer a split and score the answer, as an outside team's model would; the baselines use
nothing else.

Every name is re-exported from the module it lives in, and ``__all__`` is the declared list.
A sketch (docs/examples/own_model.py is the whole script)::

    from grasp_bench.api import Evaluator, GraspDataset, PredictionsBuilder

    test = GraspDataset("grasp_bench-tiny-v0.6.0.h5", "test", as_torch=False)
    builder = PredictionsBuilder(test.path, "test", model="mine")
    for i in range(len(test)):
        cloud = test.world_cloud(i)
        builder.add(cloud["index"], position, quaternion, width, score)  # best first
    score = Evaluator(test.path, "test").score(builder.write("predictions.h5"))
"""

from __future__ import annotations

from grasp_bench.classes import CLASSES
from grasp_bench.config import load_toml
from grasp_bench.data.dataset import SPLITS, GraspDataset
from grasp_bench.data.h5io import PredictionsBuilder, file_format, read_predictions
from grasp_bench.data.scene_dataset import SceneDataset
from grasp_bench.data.scene_predictions import ScenePredictionsBuilder
from grasp_bench.data.schema import PREDICTION_GROUPS, PREDICTION_OPTIONAL, SCENES_FORMAT
from grasp_bench.errors import (
    ConfigError,
    GraspBenchError,
    MissingDependencyError,
    SchemaError,
    SplitError,
)
from grasp_bench.files import file_sha256, json_text, write_atomic
from grasp_bench.images import save_figure
from grasp_bench.labelling.fitness import FitnessConfig, centre_factor
from grasp_bench.labelling.starts import WIDTH_MARGIN
from grasp_bench.logs import progress
from grasp_bench.loop.policy import Grasps, Observation, Policy
from grasp_bench.scoring.evaluate import Evaluator, ScoreConfig, score_json, score_table
from grasp_bench.scoring.metrics import symmetric_angle
from grasp_bench.scoring.references import REFERENCES, reference_predictions
from grasp_bench.scoring.validate import MAX_WIDTH
from grasp_bench.sensing.preprocess import normalise
from grasp_bench.simulation.gripper import GripperConfig, box_corners, gripper_boxes, world_boxes
from grasp_bench.simulation.trial_config import GraspTrialConfig
from grasp_bench.transforms import canonical, matrix_to_quat, quat_to_matrix

__all__ = [  # noqa: RUF022 (grouped by what a model does, not sorted)
    # The dataset: its reader (numpy or torch items, world-frame clouds), splits, classes.
    "CLASSES", "SPLITS", "GraspDataset",
    # Clutter scenes: each point's instance and class beside the grasp targets; which files
    # hold scenes (file_format(path) == SCENES_FORMAT); the thesis' input normalisation.
    "SceneDataset", "SCENES_FORMAT", "ScenePredictionsBuilder", "file_format", "normalise",
    # Answering a split: the builder that writes predictions.h5, its layout (docs/SCHEMA.md).
    "PREDICTION_GROUPS", "PREDICTION_OPTIONAL", "PredictionsBuilder", "read_predictions",
    # Scoring: the evaluator, its physics settings and output, the reference predictions.
    "REFERENCES", "Evaluator", "ScoreConfig", "reference_predictions", "score_json",
    "score_table", "symmetric_angle",
    # A policy in the loop (grasp-bench declutter): a capture in, ranked grasps out.
    "Grasps", "Observation", "Policy",
    # The gripper the scorer executes grasps with: its stroke, boxes and trial settings.
    "MAX_WIDTH", "GraspTrialConfig", "GripperConfig", "box_corners", "gripper_boxes",
    "world_boxes",
    # The labeller's settings a model may share: its fitness (factor 1), its width margin.
    "WIDTH_MARGIN", "FitnessConfig", "centre_factor",
    # Rotations: quaternions (w, x, y, z, w >= 0 canonical) and rotation matrices.
    "canonical", "matrix_to_quat", "quat_to_matrix",
    # The errors every function raises: one line each, GraspBenchError their base.
    "ConfigError", "GraspBenchError", "MissingDependencyError", "SchemaError", "SplitError",
    # Files, pictures, progress and settings a model's run writes and reads.
    "file_sha256", "json_text", "load_toml", "progress", "save_figure", "write_atomic",
]
