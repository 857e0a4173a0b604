"""Times Open3D and small_gicp on the frames `cargo bench --bench perception -- export DIR` writes.

    python3 core/benches/peers.py DIR
Needs `pip install open3d-cpu==0.20.* small_gicp`. Same settings as spirit's bench: point-to-plane
ICP, 0.3 m correspondence distance, at most 30 iterations, single-threaded; FPFH 0.25 m / 100 nn.
"""
import glob
import os
import sys
import time

import numpy as np
import open3d as o3d

o3d.utility.set_verbosity_level(o3d.utility.VerbosityLevel.Error)
d = sys.argv[1]
frames = sorted(glob.glob(os.path.join(d, "icp_*_source.ply")))


def rot_err_deg(a, b):
    r = a[:3, :3] @ b[:3, :3].T
    return np.degrees(np.arccos(np.clip((np.trace(r) - 1) / 2, -1, 1)))


def timed(f, reps=5):
    f()
    ts = []
    for _ in range(reps):
        t = time.perf_counter()
        out = f()
        ts.append((time.perf_counter() - t) * 1e3)
    return float(np.median(ts)), out


data = []
for src_path in frames:
    k = src_path.split("_")[-2]
    src = o3d.io.read_point_cloud(src_path)
    tgt = o3d.io.read_point_cloud(os.path.join(d, f"icp_{k}_target.ply"))
    init = np.loadtxt(os.path.join(d, f"icp_{k}_init.txt"))
    truth = np.loadtxt(os.path.join(d, f"icp_{k}_truth.txt"))
    data.append((src, tgt, init, truth))

o3d_ms, o3d_err = [], []
crit = o3d.pipelines.registration.ICPConvergenceCriteria(1e-6, 1e-6, 30)
est = o3d.pipelines.registration.TransformationEstimationPointToPlane()
for src, tgt, init, truth in data:
    ms, res = timed(lambda: o3d.pipelines.registration.registration_icp(src, tgt, 0.3, init, est, crit))
    o3d_ms.append(ms)
    o3d_err.append((rot_err_deg(res.transformation, truth), np.linalg.norm(res.transformation[:3, 3] - truth[:3, 3])))
print(f"open3d {o3d.__version__} point-to-plane ICP: mean {np.mean(o3d_ms):.2f} ms/frame, "
      f"median error {np.median([e[0] for e in o3d_err]):.3f} deg {np.median([e[1] for e in o3d_err]):.4f} m "
      f"(threads: Open3D's default)")

try:
    import small_gicp

    sg_ms, sg_err = [], []
    for src, tgt, init, truth in data:
        s = np.asarray(src.points)
        t = np.asarray(tgt.points)
        tcloud = small_gicp.PointCloud(t)
        small_gicp.estimate_normals(tcloud, num_neighbors=20, num_threads=1)
        tree = small_gicp.KdTree(tcloud, num_threads=1)
        scloud = small_gicp.PointCloud(s)

        def run():
            return small_gicp.align(tcloud, scloud, tree, init_T_target_source=init, registration_type="PLANE_ICP",
                                    max_correspondence_distance=0.3, num_threads=1, max_iterations=30)

        ms, res = timed(run)
        sg_ms.append(ms)
        sg_err.append((rot_err_deg(res.T_target_source, truth), np.linalg.norm(res.T_target_source[:3, 3] - truth[:3, 3])))
    print(f"small_gicp point-to-plane ICP (1 thread, tree prebuilt): mean {np.mean(sg_ms):.2f} ms/frame, "
          f"median error {np.median([e[0] for e in sg_err]):.3f} deg {np.median([e[1] for e in sg_err]):.4f} m")
except ImportError:
    print("small_gicp not installed")

cloud = o3d.io.read_point_cloud(os.path.join(d, "fpfh_6700.ply"))
ms, _ = timed(lambda: o3d.pipelines.registration.compute_fpfh_feature(cloud, o3d.geometry.KDTreeSearchParamHybrid(radius=0.25, max_nn=100)), reps=10)
print(f"open3d FPFH {len(cloud.points)} points: {ms:.1f} ms (threads: Open3D's default)")
