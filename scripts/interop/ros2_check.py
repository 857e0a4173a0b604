"""Outside checks of spirit's ROS 2 wire format (issue #17) with code spirit did not write:
rosbags (the ROS 2 type store, RIHS01 hashes and CDR) and zenoh's Python binding. Run by
core/tests/ros2_interop.rs in a venv made from requirements-ros2.txt.

    ros2_check.py listen ENDPOINT EXPECTED.json
        Connects to ENDPOINT, checks every topic of EXPECTED.json as a ROS 2 node would see it:
        the data key (hash = rosbags' RIHS01), the rmw_zenoh attachment, the CDR decoded by
        rosbags against the expected values, and the NN / MP liveliness tokens.
    ros2_check.py watch ENDPOINT SECONDS
        Listens to 0/spirit/** for SECONDS as a ROS 2 tool would and prints, per topic, the
        count, whether the hash is rosbags' RIHS01 of the type in the key and the attachment
        unpacks, and the last message decoded by rosbags (JSON on the last line).
    ros2_check.py bag DIR
        Opens a bag spirit exported with rosbags' rosbag2 reader and with the official mcap
        reader + mcap-ros2-support, decodes every message with both, prints counts per topic
        (JSON).
    ros2_check.py publish ENDPOINT SCENE.json
        Publishes, as a ROS 2 robot would, the PointCloud2 of SCENE.json's points (float64
        x/y/z, a float32 intensity, padded points, padded rows, two rows, NaN points) on
        /camera/depth/points, world -> base_link on /tf and base_link -> camera_link on
        /tf_static, with attachments and tokens, until killed.
"""
import json
import struct
import sys
import time

import numpy as np
import zenoh
from rosbags.typesys import Stores, get_typestore

TS = get_typestore(Stores.ROS2_JAZZY)
T = TS.types


def dds(type_name):
    pkg, _, name = type_name.split("/")
    return f"{pkg}::msg::dds_::{name}_"


def session(endpoint):
    config = zenoh.Config()
    config.insert_json5("mode", '"peer"')
    config.insert_json5("connect/endpoints", json.dumps([endpoint]))
    config.insert_json5("listen/endpoints", "[]")
    config.insert_json5("scouting/multicast/enabled", "false")
    return zenoh.open(config)


def stamp_ns(header):
    return header.stamp.sec * 1_000_000_000 + header.stamp.nanosec


def check_pose(msg, want, fail):
    if msg.header.frame_id != want["frame_id"]:
        fail(f"frame_id {msg.header.frame_id!r} != {want['frame_id']!r}")
    if stamp_ns(msg.header) != want["stamp_ns"]:
        fail(f"stamp {stamp_ns(msg.header)} != {want['stamp_ns']}")
    p, q = msg.pose.pose.position, msg.pose.pose.orientation
    got = [p.x, p.y, p.z, q.x, q.y, q.z, q.w]
    if not np.allclose(got, want["pose_xyz_qxyzw"], atol=1e-12):
        fail(f"pose {got} != {want['pose_xyz_qxyzw']}")
    cov = list(msg.pose.covariance)
    if not np.allclose(cov, want["covariance_row_major"], rtol=0, atol=0):
        fail(f"covariance {cov} != {want['covariance_row_major']}")


def check_cloud(msg, want, fail):
    if msg.header.frame_id != want["frame_id"]:
        fail(f"frame_id {msg.header.frame_id!r}")
    fields = {f.name: (f.offset, f.datatype, f.count) for f in msg.fields}
    if set(fields) != {"x", "y", "z"} or any(v[1] != 7 for v in fields.values()):
        fail(f"fields {fields}")
    n = msg.width * msg.height
    data = np.frombuffer(bytes(msg.data), dtype=np.uint8).reshape(msg.height, msg.row_step)
    out = np.zeros((n, 3))
    for axis, name in enumerate("xyz"):
        off = fields[name][0]
        col = data[:, : msg.width * msg.point_step].reshape(-1, msg.point_step)[:, off : off + 4]
        out[:, axis] = col.copy().view("<f4").reshape(-1)
    if not np.allclose(out, np.array(want["points"]), atol=1e-6):
        fail("points differ")


def listen(endpoint, expected_path):
    with open(expected_path) as f:
        expected = json.load(f)
    failures = []
    seen = {}
    with session(endpoint) as s:
        def on_sample(sample):
            seen.setdefault(str(sample.key_expr), sample)

        sub = s.declare_subscriber("0/**", on_sample)
        deadline = time.time() + 15
        keys = {}
        for topic in expected["topics"]:
            keys[topic["topic"]] = f"0/{topic['topic'].strip('/')}/{dds(topic['type'])}/{TS.hash_rihs01(topic['type'])}"
        while time.time() < deadline and not all(k in seen for k in keys.values()):
            time.sleep(0.05)
        for topic in expected["topics"]:
            name = topic["topic"]

            def fail(text, name=name):
                failures.append(f"{name}: {text}")

            key = keys[name]
            sample = seen.get(key)
            if sample is None:
                fail(f"nothing on {key}; keys seen: {sorted(seen)}")
                continue
            att = sample.attachment
            if att is None:
                fail("no attachment")
            else:
                raw = att.to_bytes()
                if len(raw) != 33:
                    fail(f"attachment of {len(raw)} bytes")
                else:
                    seq, src_ts, gid_len, gid = struct.unpack("<qqB16s", raw)
                    if seq < 1 or gid_len != 16 or abs(src_ts - time.time_ns()) > 60e9:
                        fail(f"attachment seq {seq} ts {src_ts} gid_len {gid_len}")
            payload = sample.payload.to_bytes()
            if payload[:4] != b"\x00\x01\x00\x00":
                fail(f"encapsulation {payload[:4].hex()}")
            msg = TS.deserialize_cdr(payload, topic["type"])
            if topic["type"] == "geometry_msgs/msg/PoseWithCovarianceStamped":
                check_pose(msg, topic["values"], fail)
            elif topic["type"] == "sensor_msgs/msg/PointCloud2":
                check_cloud(msg, topic["values"], fail)
            # Round trip through rosbags' own encoder gives the same bytes.
            if bytes(TS.serialize_cdr(msg, topic["type"])) != payload:
                fail("rosbags re-encodes other bytes")
            print(f"ok {name}: key, attachment, CDR ({len(payload)} bytes)")
        sub.undeclare()
        tokens = [str(r.ok.key_expr) for r in s.liveliness().get("@ros2_lv/**", timeout=5) if r.ok]
        node = expected["node"]
        if not any(t.endswith(f"/NN/%/%/{node}") for t in tokens):
            failures.append(f"no NN token for {node} in {tokens}")
        for topic in expected["topics"]:
            mangled = "%" + topic["topic"].strip("/").replace("/", "%")
            want = f"/MP/%/%/{node}/{mangled}/{dds(topic['type'])}/{TS.hash_rihs01(topic['type'])}/"
            if not any(want in t for t in tokens):
                failures.append(f"no MP token containing {want} in {tokens}")
        print(f"ok tokens: {len(tokens)}")
    for f in failures:
        print("FAIL", f)
    return 1 if failures else 0


def token(zid, entity, kind, node, topic=None, type_name=None, qos="::,10:,:,:,,"):
    base = f"@ros2_lv/0/{zid}/0/{entity}/{kind}/%/%/{node}"
    if topic is None:
        return base
    mangled = "%" + topic.strip("/").replace("/", "%")
    return f"{base}/{mangled}/{dds(type_name)}/{TS.hash_rihs01(type_name)}/{qos}"


def publish(endpoint, scene_path):
    with open(scene_path) as f:
        scene = json.load(f)
    PointField = T["sensor_msgs/msg/PointField"]
    Header = T["std_msgs/msg/Header"]
    Time = T["builtin_interfaces/msg/Time"]
    pts = np.array(scene["points"], dtype=np.float64)
    width = len(pts) // 2
    pts = pts[: 2 * width].copy()
    # No return on two pixels: NaN, as depth drivers mark them in organised clouds.
    pts[0] = np.nan
    pts[width] = np.nan
    point_step, row_pad = 40, 8
    row_step = width * point_step + row_pad
    data = np.zeros((2, row_step), dtype=np.uint8)
    for r in range(2):
        rows = np.zeros((width, point_step), dtype=np.uint8)
        rows[:, 0:24] = pts[r * width : (r + 1) * width].astype("<f8").view(np.uint8).reshape(width, 24)
        rows[:, 24:28] = np.full(width, 0.5, dtype="<f4").view(np.uint8).reshape(width, 4)
        data[r, : width * point_step] = rows.reshape(-1)
    stamp = scene["stamp_ns"]
    header = Header(stamp=Time(sec=stamp // 1_000_000_000, nanosec=stamp % 1_000_000_000), frame_id="camera_link")
    cloud = T["sensor_msgs/msg/PointCloud2"](
        header=header,
        height=2,
        width=width,
        fields=[
            PointField(name="x", offset=0, datatype=8, count=1),
            PointField(name="y", offset=8, datatype=8, count=1),
            PointField(name="z", offset=16, datatype=8, count=1),
            PointField(name="intensity", offset=24, datatype=7, count=1),
        ],
        is_bigendian=False,
        point_step=point_step,
        row_step=row_step,
        data=data.reshape(-1),
        is_dense=False,
    )
    V3, Q = T["geometry_msgs/msg/Vector3"], T["geometry_msgs/msg/Quaternion"]

    def tf(parent, child, stamp_ns, xyz_qxyzw):
        x, y, z, qx, qy, qz, qw = xyz_qxyzw
        return T["geometry_msgs/msg/TransformStamped"](
            header=Header(stamp=Time(sec=stamp_ns // 1_000_000_000, nanosec=stamp_ns % 1_000_000_000), frame_id=parent),
            child_frame_id=child,
            transform=T["geometry_msgs/msg/Transform"](translation=V3(x=x, y=y, z=z), rotation=Q(x=qx, y=qy, z=qz, w=qw)),
        )

    tfm = T["tf2_msgs/msg/TFMessage"]
    base_from_tool = scene.get("base_from_tool", [0.0, 0.0, -1.0, 0.0, 0.0, 0.0, 1.0])
    # The tool hangs from the base in the dynamic messages (an arm joint moves it).
    dynamic = [
        tfm(transforms=[tf("world", "base_link", stamp + dt, scene["world_from_base"]), tf("base_link", "tool0", stamp + dt, base_from_tool)])
        for dt in (-50_000_000, 50_000_000)
    ]
    static = tfm(transforms=[tf("base_link", "camera_link", 0, scene["base_from_camera"])])
    P, Pose = T["geometry_msgs/msg/Point"], T["geometry_msgs/msg/Pose"]
    hx, hy, hz, hqx, hqy, hqz, hqw = scene.get("world_from_hand", [0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0])
    hand = T["geometry_msgs/msg/PoseStamped"](
        header=Header(stamp=Time(sec=stamp // 1_000_000_000, nanosec=stamp % 1_000_000_000), frame_id="world"),
        pose=Pose(position=P(x=hx, y=hy, z=hz), orientation=Q(x=hqx, y=hqy, z=hqz, w=hqw)),
    )
    joints = T["sensor_msgs/msg/JointState"](
        header=header,
        name=["shoulder", "valve"],
        position=np.array([0.1, scene.get("valve_angle", 0.0)], dtype=np.float64),
        velocity=np.array([], dtype=np.float64),
        effort=np.array([], dtype=np.float64),
    )
    joy = T["sensor_msgs/msg/Joy"](header=header, axes=np.array([0.0], dtype=np.float32), buttons=np.array([1, 0], dtype=np.int32))
    topics = [
        ("/camera/depth/points", "sensor_msgs/msg/PointCloud2", [cloud], "2::,5:,:,:,,"),
        ("/tf", "tf2_msgs/msg/TFMessage", dynamic, "::,100:,:,:,,"),
        ("/tf_static", "tf2_msgs/msg/TFMessage", [static], "::,1:,:,:,,"),
        ("/task_mode", "std_msgs/msg/String", [T["std_msgs/msg/String"](data=scene.get("mode", "grasp_valve"))], "::,1:,:,:,,"),
        ("/joint_states", "sensor_msgs/msg/JointState", [joints], "::,10:,:,:,,"),
        ("/haptic/pose", "geometry_msgs/msg/PoseStamped", [hand], "::,10:,:,:,,"),
        ("/haptic/joy", "sensor_msgs/msg/Joy", [joy], "::,10:,:,:,,"),
    ]
    with session(endpoint) as s:
        zid = str(s.zid())
        live = [s.liveliness().declare_token(token(zid, 0, "NN", "ros_robot"))]
        pubs = []
        for i, (topic, type_name, msgs, qos) in enumerate(topics):
            key = f"0/{topic.strip('/')}/{dds(type_name)}/{TS.hash_rihs01(type_name)}"
            live.append(s.liveliness().declare_token(token(zid, i + 1, "MP", "ros_robot", topic, type_name, qos)))
            payloads = [bytes(TS.serialize_cdr(m, type_name)) for m in msgs]
            pubs.append((s.declare_publisher(key), payloads, bytes([i + 1]) * 16))
        seq = 0
        print("publishing", flush=True)
        while True:
            seq += 1
            # /tf streams as a robot's does: every cycle 100 ms later (the first cycle brackets
            # the cloud's stamp; the pose itself is constant).
            later = (seq - 1) * 100_000_000
            pubs[1] = (pubs[1][0], [bytes(TS.serialize_cdr(tfm(transforms=[tf("world", "base_link", stamp + dt + later, scene["world_from_base"]), tf("base_link", "tool0", stamp + dt + later, base_from_tool)]), "tf2_msgs/msg/TFMessage")) for dt in (-50_000_000, 50_000_000)], pubs[1][2])
            for pub, payloads, gid in pubs:
                for p in payloads:
                    pub.put(p, attachment=struct.pack("<qqB16s", seq, time.time_ns(), 16, gid))
            # A sample without rmw_zenoh's attachment (rmw_zenoh drops it; spirit must refuse it).
            pubs[4][0].put(pubs[4][1][0])
            time.sleep(0.1)


TYPES = {dds(t): t for t in TS.types if "/msg/" in t}


def as_plain(msg, type_name):
    if type_name == "geometry_msgs/msg/PoseWithCovarianceStamped":
        p, q = msg.pose.pose.position, msg.pose.pose.orientation
        return {"frame_id": msg.header.frame_id, "stamp_ns": stamp_ns(msg.header),
                "pose_xyz_qxyzw": [p.x, p.y, p.z, q.x, q.y, q.z, q.w],
                "covariance_row_major": [float(v) for v in msg.pose.covariance]}
    if type_name == "diagnostic_msgs/msg/DiagnosticArray":
        return [{"level": int(s.level), "name": s.name, "message": s.message,
                 "hardware_id": s.hardware_id, "values": {kv.key: kv.value for kv in s.values}}
                for s in msg.status]
    if type_name == "geometry_msgs/msg/WrenchStamped":
        f, t = msg.wrench.force, msg.wrench.torque
        return {"frame_id": msg.header.frame_id, "force": [f.x, f.y, f.z], "torque": [t.x, t.y, t.z]}
    return str(msg)


def watch(endpoint, seconds):
    found = {}
    with session(endpoint) as s:
        def on_sample(sample):
            key = str(sample.key_expr)
            parts = key.split("/")
            entry = found.setdefault("/" + "/".join(parts[1:-2]), {"count": 0, "problems": []})
            entry["count"] += 1
            type_name = TYPES.get(parts[-2])
            if type_name is None:
                entry["problems"].append(f"unknown type {parts[-2]}")
                return
            entry["type"] = type_name
            if parts[-1] != TS.hash_rihs01(type_name):
                entry["problems"].append(f"hash {parts[-1]}")
            att = sample.attachment
            raw = att.to_bytes() if att is not None else b""
            if len(raw) != 33 or struct.unpack("<qqB16s", raw)[2] != 16:
                entry["problems"].append(f"attachment {raw.hex()}")
            payload = sample.payload.to_bytes()
            msg = TS.deserialize_cdr(payload, type_name)
            if bytes(TS.serialize_cdr(msg, type_name)) != payload:
                entry["problems"].append("rosbags re-encodes other bytes")
            entry["last"] = as_plain(msg, type_name)

        sub = s.declare_subscriber("0/spirit/**", on_sample)
        time.sleep(seconds)
        sub.undeclare()
        tokens = [str(r.ok.key_expr) for r in s.liveliness().get("@ros2_lv/**", timeout=5) if r.ok]
    for entry in found.values():
        entry["problems"] = entry["problems"][:5]
    print(json.dumps({"topics": found, "tokens": tokens}))
    return 0


def bag(path):
    from pathlib import Path

    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory
    from rosbags.rosbag2 import Reader

    out = {"rosbags": {}, "mcap": {}, "profile": None, "problems": []}
    with Reader(Path(path)) as reader:
        for conn, _, raw in reader.messages():
            TS.deserialize_cdr(raw, conn.msgtype)
            out["rosbags"][conn.topic] = out["rosbags"].get(conn.topic, 0) + 1
            if conn.digest and conn.digest != TS.hash_rihs01(conn.msgtype):
                out["problems"].append(f"{conn.topic}: hash {conn.digest}")
    mcaps = sorted(Path(path).glob("*.mcap"))
    with open(mcaps[0], "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        out["profile"] = reader.get_header().profile
        for schema, channel, message, decoded in reader.iter_decoded_messages():
            if schema.encoding != "ros2msg" or channel.message_encoding != "cdr":
                out["problems"].append(f"{channel.topic}: {schema.encoding}/{channel.message_encoding}")
            if "topic_type_hash" not in channel.metadata or "offered_qos_profiles" not in channel.metadata:
                out["problems"].append(f"{channel.topic}: metadata {channel.metadata}")
            out["mcap"][channel.topic] = out["mcap"].get(channel.topic, 0) + 1
    print(json.dumps(out))
    return 0


def hashes(type_names):
    """rosbags' RIHS01 of each type, as one JSON object."""
    print(json.dumps({t: TS.hash_rihs01(t) for t in type_names}))
    return 0


if __name__ == "__main__":
    if len(sys.argv) >= 3 and sys.argv[1] == "hashes":
        sys.exit(hashes(sys.argv[2:]))
    if len(sys.argv) == 3 and sys.argv[1] == "bag":
        sys.exit(bag(sys.argv[2]))
    if len(sys.argv) == 4 and sys.argv[1] == "watch":
        sys.exit(watch(sys.argv[2], float(sys.argv[3])))
    if len(sys.argv) == 4 and sys.argv[1] == "listen":
        sys.exit(listen(sys.argv[2], sys.argv[3]))
    if len(sys.argv) == 4 and sys.argv[1] == "publish":
        sys.exit(publish(sys.argv[2], sys.argv[3]))
    print(__doc__)
    sys.exit(2)
