"""Times Open3D and small_gicp beside spirit.

    python3 core/benches/peers.py DIR             # the mock-up frames of `--bench perception -- export DIR`
    python3 core/benches/peers.py --scenes DIR    # the generated scenes of `--bench icp_scenes -- DIR`
    python3 core/benches/peers.py --global DIR    # whole scenes of `--bench global_scenes -- DIR`
Needs `pip install open3d-cpu==0.20.* small_gicp`. Same settings as spirit's bench: point-to-plane
ICP, 0.3 m correspondence distance, at most 30 iterations; FPFH 0.25 m / 100 nn.

With --scenes, Open3D runs in child processes with OMP_NUM_THREADS=1 and =2 (OpenMP reads it once,
at import) and small_gicp with num_threads 1 and 2; spirit's figures come from DIR/spirit.json,
written by the same run of the Rust bench, and the ratios are spirit's time over the peer's.
"""
import glob
import json
import os
import sys
import time

import numpy as np
import open3d as o3d

o3d.utility.set_verbosity_level(o3d.utility.VerbosityLevel.Error)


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


def scene_cases(d):
    out = []
    for src_path in sorted(glob.glob(os.path.join(d, "scene_*_source.ply"))):
        k = src_path.split("_")[-2]
        out.append((
            int(k),
            o3d.io.read_point_cloud(src_path),
            o3d.io.read_point_cloud(os.path.join(d, f"scene_{k}_target.ply")),
            np.loadtxt(os.path.join(d, f"scene_{k}_init.txt")),
            np.loadtxt(os.path.join(d, f"scene_{k}_truth.txt")),
        ))
    return out


def o3d_worker(d):
    """One process, one OMP_NUM_THREADS: Open3D's ICP on every case, as JSON on stdout."""
    crit = o3d.pipelines.registration.ICPConvergenceCriteria(1e-6, 1e-6, 30)
    est = o3d.pipelines.registration.TransformationEstimationPointToPlane()
    rows = []
    for k, src, tgt, init, truth in scene_cases(d):
        ms, res = timed(lambda: o3d.pipelines.registration.registration_icp(src, tgt, 0.3, init, est, crit))
        rows.append({"case": k, "ms": ms, "rot": rot_err_deg(res.transformation, truth),
                     "trans": float(np.linalg.norm(res.transformation[:3, 3] - truth[:3, 3]))})
    print(json.dumps(rows))


def ok(rot, trans):
    return bool(np.isfinite(rot) and rot < 5.0 and trans < 0.1)


def scenes(d):
    import subprocess
    spirit = {r["case"]: r for r in json.load(open(os.path.join(d, "spirit.json")))}
    peers = {}
    for t in (1, 2):
        env = dict(os.environ, OMP_NUM_THREADS=str(t))
        out = subprocess.run([sys.executable, __file__, "--o3d-worker", d], env=env, check=True,
                             capture_output=True, text=True).stdout
        peers[f"open3d_{t}"] = {r["case"]: r for r in json.loads(out.strip().splitlines()[-1])}
    try:
        import small_gicp
        for t in (1, 2):
            rows = {}
            for k, src, tgt, init, truth in scene_cases(d):
                tcloud = small_gicp.PointCloud(np.asarray(tgt.points))
                small_gicp.estimate_normals(tcloud, num_neighbors=20, num_threads=t)
                tree = small_gicp.KdTree(tcloud, num_threads=t)
                scloud = small_gicp.PointCloud(np.asarray(src.points))

                def run():
                    return small_gicp.align(tcloud, scloud, tree, init_T_target_source=init,
                                            registration_type="PLANE_ICP", max_correspondence_distance=0.3,
                                            num_threads=t, max_iterations=30)

                ms, res = timed(run)
                rows[k] = {"ms": ms, "rot": rot_err_deg(res.T_target_source, truth),
                           "trans": float(np.linalg.norm(res.T_target_source[:3, 3] - truth[:3, 3]))}
            peers[f"small_gicp_{t}"] = rows
    except ImportError:
        print("small_gicp not installed")
    print(f"{'case':<24}{'src':>7}{'tgt':>8}  {'spirit 1/2 thr (+tree)':>24}  {'open3d 1/2 thr':>16}  {'small_gicp 1/2':>16}  errors spirit / open3d")
    for k in sorted(spirit):
        s = spirit[k]
        o1, o2 = peers["open3d_1"][k], peers["open3d_2"][k]
        g = [peers.get(f"small_gicp_{t}", {}).get(k, {"ms": float("nan")})["ms"] for t in (1, 2)]
        print(f"{s['name']:<24}{s['source_points']:>7}{s['target_points']:>8}  "
              f"{s['icp_ms_1']:>7.2f} {s['icp_ms_2']:>6.2f} (+{s['tree_ms']:>5.2f})  "
              f"{o1['ms']:>7.2f} {o2['ms']:>7.2f}  {g[0]:>7.2f} {g[1]:>7.2f}  "
              f"{s['rot_err_deg']:.3f}° {s['trans_err_m'] * 1e3:.1f} mm / {o1['rot']:.3f}° {o1['trans'] * 1e3:.1f} mm")
    ks = sorted(spirit)
    for t in (1, 2):
        sp = np.array([spirit[k][f"icp_ms_{t}"] for k in ks])
        tree = np.array([spirit[k]["tree_ms"] for k in ks])
        o = np.array([peers[f"open3d_{t}"][k]["ms"] for k in ks])
        line = (f"{t} thread{'s' if t > 1 else ' '}: spirit {sp.mean():.2f} ms/case, open3d {o.mean():.2f}: ratio "
                f"{sp.sum() / o.sum():.3f} (median per case {np.median(sp / o):.3f}); with spirit's tree build "
                f"{(sp + tree).sum() / o.sum():.3f}")
        if f"small_gicp_{t}" in peers:
            g = np.array([peers[f"small_gicp_{t}"][k]["ms"] for k in ks])
            line += f"; small_gicp {g.mean():.2f} ms/case (spirit/small_gicp {sp.sum() / g.sum():.3f})"
        print(line)
    for name, get in [("spirit", lambda k: (spirit[k]["rot_err_deg"], spirit[k]["trans_err_m"]))] + [
            (p, (lambda p: lambda k: (peers[p][k]["rot"], peers[p][k]["trans"]))(p)) for p in peers]:
        errs = [get(k) for k in ks]
        good = sum(ok(r, t) for r, t in errs)
        print(f"{name:<14} success {good}/{len(ks)} (5°, 0.1 m); median error {np.median([e[0] for e in errs]):.3f}° "
              f"{np.median([e[1] for e in errs]) * 1e3:.2f} mm")


def global_cases(d):
    out = []
    for src_path in sorted(glob.glob(os.path.join(d, "global_*_source.ply"))):
        k = src_path.split("_")[-2]
        out.append((
            int(k),
            o3d.io.read_point_cloud(src_path),
            o3d.io.read_point_cloud(os.path.join(d, f"global_{k}_target.ply")),
            np.loadtxt(os.path.join(d, f"global_{k}_truth.txt")),
        ))
    return out


def o3d_global_worker(d, mutual):
    """Open3D's tutorial global registration per frame, the target prepared once: the source's
    voxel down-sampling, normals (2 voxels, 30) facing the sensor, FPFH (5 voxels, 100), RANSAC on
    feature matches (1.5 voxels, edge-length 0.9 and distance checkers, 100 000 samples, 0.999)
    and point-to-plane ICP (2 voxels, 30 iterations), as JSON on stdout."""
    spirit = {r["case"]: r for r in json.load(open(os.path.join(d, "global.json")))}
    reg = o3d.pipelines.registration
    rows = []
    for k, src, tgt, truth in global_cases(d):
        v = spirit[k]["voxel_m"]
        tgt_fpfh = reg.compute_fpfh_feature(tgt, o3d.geometry.KDTreeSearchParamHybrid(radius=5 * v, max_nn=100))

        def run():
            s = src.voxel_down_sample(v)
            s.estimate_normals(o3d.geometry.KDTreeSearchParamHybrid(radius=2 * v, max_nn=30))
            s.orient_normals_towards_camera_location(np.zeros(3))
            f = reg.compute_fpfh_feature(s, o3d.geometry.KDTreeSearchParamHybrid(radius=5 * v, max_nn=100))
            g = reg.registration_ransac_based_on_feature_matching(
                s, tgt, f, tgt_fpfh, mutual, 1.5 * v, reg.TransformationEstimationPointToPoint(False), 3,
                [reg.CorrespondenceCheckerBasedOnEdgeLength(0.9), reg.CorrespondenceCheckerBasedOnDistance(1.5 * v)],
                reg.RANSACConvergenceCriteria(100000, 0.999))
            return reg.registration_icp(s, tgt, 2 * v, g.transformation,
                                        reg.TransformationEstimationPointToPlane(),
                                        reg.ICPConvergenceCriteria(1e-6, 1e-6, 30))

        # One run per seed after a warm-up (RANSAC's success is a draw), as spirit's bench.
        run()
        times, results = [], []
        for seed in range(int(os.environ.get("PEERS_SEEDS", "5"))):
            o3d.utility.random.seed(1000 * k + seed)
            t = time.perf_counter()
            res = run()
            times.append((time.perf_counter() - t) * 1e3)
            results.append((rot_err_deg(res.transformation, truth),
                            float(np.linalg.norm(res.transformation[:3, 3] - truth[:3, 3]))))
        rows.append({"case": k, "ms": float(np.median(times)), "rot": results[0][0], "trans": results[0][1],
                     "successes": sum(ok(r, t) for r, t in results), "runs": len(results)})
        print(json.dumps(rows[-1]), file=sys.stderr)
    print(json.dumps(rows))


def global_scenes(d):
    import subprocess
    # A failed registration's errors are NaN in Rust, null in JSON.
    spirit = {r["case"]: {k: (float("nan") if v is None else v) for k, v in r.items()}
              for r in json.load(open(os.path.join(d, "global.json")))}
    peers = {}
    for t in (1, 2):
        for mutual in (True,):
            env = dict(os.environ, OMP_NUM_THREADS=str(t))
            out = subprocess.run([sys.executable, __file__, "--o3d-global-worker", d, str(int(mutual))], env=env,
                                 check=True, capture_output=True, text=True).stdout
            peers[f"open3d_{'mutual' if mutual else 'all'}_{t}"] = {
                r["case"]: r for r in json.loads(out.strip().splitlines()[-1])}
    ks = sorted(spirit)
    print(f"{'case':<22}{'raw src':>8}{'tgt':>8}  {'spirit ransac+icp 1/2 thr':>30}  "
          + "  ".join(f"{p:>28}" for p in peers))
    for k in ks:
        s = spirit[k]
        line = (f"{s['name']:<22}{s['raw_source_points']:>8}{s['target_points']:>8}  "
                f"{s['ransac_icp_ms_1']:>7.0f} {s['ransac_icp_ms_2']:>6.0f} ms "
                f"{s['ransac_icp_successes_1']}/{s['ransac_icp_runs_1']} ok")
        for p in peers:
            o = peers[p][k]
            line += f"  {o['ms']:>8.0f} ms {o['successes']}/{o['runs']} ok"
        print(line)
    for t in (1, 2):
        sp = np.array([spirit[k][f"ransac_icp_ms_{t}"] for k in ks])
        good = sum(spirit[k][f"ransac_icp_successes_{t}"] for k in ks)
        runs = sum(spirit[k][f"ransac_icp_runs_{t}"] for k in ks)
        solved = sum(spirit[k][f"ransac_icp_successes_{t}"] > 0 for k in ks)
        line = (f"{t} thread{'s' if t > 1 else ' '}: spirit ransac+icp {good}/{runs} runs ({solved} cases ever), "
                f"{sp.mean():.0f} ms/frame")
        for p in peers:
            if p.endswith(f"_{t}"):
                o = np.array([peers[p][k]["ms"] for k in ks])
                g = sum(peers[p][k]["successes"] for k in ks)
                r = sum(peers[p][k]["runs"] for k in ks)
                sv = sum(peers[p][k]["successes"] > 0 for k in ks)
                line += (f"; {p} {g}/{r} runs ({sv} cases ever), {o.mean():.0f} ms/frame "
                         f"(spirit/peer {sp.sum() / o.sum():.3f})")
        print(line)


if len(sys.argv) > 3 and sys.argv[1] == "--o3d-global-worker":
    o3d_global_worker(sys.argv[2], sys.argv[3] == "1")
    sys.exit(0)
if len(sys.argv) > 2 and sys.argv[1] == "--global":
    global_scenes(sys.argv[2])
    sys.exit(0)
if len(sys.argv) > 2 and sys.argv[1] == "--o3d-worker":
    o3d_worker(sys.argv[2])
    sys.exit(0)
if len(sys.argv) > 2 and sys.argv[1] == "--scenes":
    scenes(sys.argv[2])
    sys.exit(0)
d = sys.argv[1]
frames = sorted(glob.glob(os.path.join(d, "icp_*_source.ply")))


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
