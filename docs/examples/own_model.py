"""Your own model on a benchmark split, through grasp_bench.api only: a nearest-centroid
classifier over the train clouds and one grasp from above at each cloud's centroid. Like
VGN or Contact-GraspNet it has no per-point outputs: its file leaves them out, and the
score reports those metrics as not given. Run: python own_model.py DATASET.h5 OUT.h5"""

import sys

from grasp_bench import api  # before numpy: grasp_bench pins numpy's CPU-dependent code

# isort: split
import numpy as np


def shape(points):
    """A cloud's spread along its three principal axes (m), largest first."""
    return np.linalg.svd(points - points.mean(axis=0), compute_uv=False) / np.sqrt(len(points))


def main(dataset, out, physics=True):
    train = api.GraspDataset(dataset, "train", as_torch=False)
    x = np.array([shape(train.world_cloud(i)["points"]) for i in range(len(train))])
    y = np.array([int(train[i]["class_id"]) for i in range(len(train))])
    means = {c: x[y == c].mean(axis=0) for c in set(y.tolist())}
    test = api.GraspDataset(dataset, "test", as_torch=False)
    builder = api.PredictionsBuilder(dataset, "test", model="centroid-from-above")
    for i in range(len(test)):
        cloud = test.world_cloud(i)
        pts = cloud["points"]
        # Nearer a class' mean shape, likelier; a class the train split lacks, least likely.
        scores = [-np.linalg.norm(shape(pts) - means[c]) if c in means else -1e9
                  for c in range(len(api.CLASSES))]
        xy = pts[:, :2] - pts[:, :2].mean(axis=0)
        narrow = np.append(np.linalg.svd(xy, full_matrices=False)[2][1], 0.0)
        down = np.array([0.0, 0.0, -1.0])  # approach (x) down, closing (y) across the narrow axis
        q = api.matrix_to_quat(np.column_stack([down, narrow, np.cross(down, narrow)]))
        width = min(np.ptp(xy @ narrow[:2]) + 0.02, api.MAX_WIDTH)
        centre = [*pts[:, :2].mean(axis=0), max(pts[:, 2].max() - 0.03, 0.04)]
        builder.add(cloud["index"], [centre], [q], [width], [1.0], class_scores=scores)
    return api.Evaluator(dataset, "test").score(builder.write(out), physics=physics)


if __name__ == "__main__":
    print(api.score_table(main(sys.argv[1], sys.argv[2])))
