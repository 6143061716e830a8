#!/usr/bin/python3
"""One IK query to a poise-ik-server, with Debian's python3-grpcio.

The stubs are generated at run time from proto/ik_service.proto (python3-grpc-tools) into a
temporary folder, so nothing generated is committed and the client always matches the proto.

  /usr/bin/python3 examples/python/ik_client.py --server 127.0.0.1:50051 --hand right \
      --goal 0.15 -0.12 0.55 [--start r_elbow_y=-0.4 ...] [--tolerance 0.001] [--token T] \
      [--tls-ca cert.pem] [--json] [--timeout-ms 5000]

Positions are metres in the frame W (centre of the right sole, x forward, y left, z up).
Exit codes: 0 answered, 2 bad input (INVALID_ARGUMENT), 1 other gRPC errors.
"""
import argparse
import json
import os
import shutil
import sys
import tempfile

PROTO_DIR = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "..", "proto")


def load_stubs(proto_dir):
    """Generates ik_service_pb2(_grpc) into a temporary folder and imports them."""
    from grpc_tools import protoc  # python3-grpc-tools

    out = tempfile.mkdtemp(prefix="poise_ik_stubs_")
    try:
        rc = protoc.main(["protoc", "-I" + proto_dir, "--python_out=" + out, "--grpc_python_out=" + out,
                          os.path.join(proto_dir, "ik_service.proto")])
        if rc != 0:
            raise RuntimeError("grpc_tools.protoc failed on %s/ik_service.proto" % proto_dir)
        sys.path.insert(0, out)
        import ik_service_pb2
        import ik_service_pb2_grpc
        return ik_service_pb2, ik_service_pb2_grpc
    finally:
        shutil.rmtree(out, ignore_errors=True)  # the modules are loaded; the files are no longer needed


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--server", required=True, help="HOST:PORT")
    ap.add_argument("--hand", required=True)
    ap.add_argument("--goal", nargs=3, type=float, required=True, metavar=("X", "Y", "Z"))
    ap.add_argument("--start", action="append", default=[], metavar="NAME=RAD")
    ap.add_argument("--tolerance", type=float)
    ap.add_argument("--token")
    ap.add_argument("--tls-ca")
    ap.add_argument("--json", action="store_true")
    ap.add_argument("--timeout-ms", type=int, default=5000)
    ap.add_argument("--proto-dir", default=PROTO_DIR)
    args = ap.parse_args()

    import grpc

    pb, pb_grpc = load_stubs(os.path.abspath(args.proto_dir))
    if args.tls_ca:
        with open(args.tls_ca, "rb") as f:
            channel = grpc.secure_channel(args.server, grpc.ssl_channel_credentials(root_certificates=f.read()))
    else:
        channel = grpc.insecure_channel(args.server)
    stub = pb_grpc.IkServiceStub(channel)
    metadata = [("authorization", "Bearer " + args.token)] if args.token else []
    timeout = args.timeout_ms / 1000.0

    req = pb.SolveRequest(hand=args.hand, goal=pb.Vector3(x=args.goal[0], y=args.goal[1], z=args.goal[2]),
                          return_trajectory=False)
    for s in args.start:
        name, sep, value = s.partition("=")
        if not sep or not name:
            print("ik_client: error: --start: expected NAME=RAD, got '%s'" % s, file=sys.stderr)
            return 2
        req.start.joints.add(name=name, position=float(value))
    if args.tolerance is not None:
        req.tolerance = args.tolerance

    try:
        info = stub.GetModelInfo(pb.GetModelInfoRequest(), timeout=timeout, metadata=metadata)
        resp = stub.Solve(req, timeout=timeout, metadata=metadata)
    except grpc.RpcError as e:
        print("ik_client: error: %s: %s" % (e.code().name, e.details()), file=sys.stderr)
        return 2 if e.code() == grpc.StatusCode.INVALID_ARGUMENT else 1
    names = [j.name for j in info.actuated_joints]
    out = {
        "status": pb.SolveStatus.Name(resp.status),
        "message": resp.message,
        "final_error": resp.final_error,
        "q_final": dict(zip(names, resp.q_final)),
        "hand_final": [resp.hand_final.x, resp.hand_final.y, resp.hand_final.z],
        "steps": resp.steps,
        "min_stability_margin": resp.min_stability_margin,
        "min_collision_distance": resp.min_collision_distance,
        "policy_version": resp.policy_version,
        "solve_time_ms": resp.solve_time_ms,
        "robot": info.robot_name,
    }
    if args.json:
        print(json.dumps(out, indent=2))
    else:
        print("%s  error %.3f mm  steps %d  min ZMP margin %.1f mm  solve %.2f ms  (%s, policy v%d)" % (
            out["status"], resp.final_error * 1e3, resp.steps, resp.min_stability_margin * 1e3, resp.solve_time_ms,
            info.robot_name, resp.policy_version))
    return 0


if __name__ == "__main__":
    sys.exit(main())
