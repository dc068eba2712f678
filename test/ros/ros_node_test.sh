#!/bin/bash
# feeler_node against a real rosmaster and rosbag play (CTest `ros_node`).
#   ros_node_test.sh FEELER_CLI FEELER_NODE SOURCE_DIR
# Phase A: a simulated pool_wall bag played once (--clock at 1 kHz); the
# contacts the node publishes are compared with `feeler reconstruct` on the
# same bag (test/ros/compare.py states the tolerances). Phase B: the bag again
# (time goes back: the node resets), its haptic topic from a second rosbag
# process that is killed after 3 s and restarted 2 s later (a lost topic and a
# restarted publisher); then the save_map service and a clean shutdown
# (SIGINT: exit 0 within 5 s). Exit 77 (skipped) without ROS.
set -u
cli=$1 node=$2 src=$3
skip() { echo "SKIP: $*"; exit 77; }
[ -x "$node" ] || skip "feeler_node not built (ROS 1 roscpp or message headers not found)"
for t in rosmaster rosbag rosparam; do
  command -v $t > /dev/null || skip "$t not found (install ROS 1: scripts/setup.sh)"
done
/usr/bin/python3 -c 'import rospy, numpy' 2> /dev/null || skip "rospy or numpy missing for /usr/bin/python3"

work=$(mktemp -d /tmp/feeler_ros_test.XXXXXX)
pids=()
cleanup() {
  for p in "${pids[@]}"; do kill "$p" 2> /dev/null; done
  wait 2> /dev/null
  [ -n "${FEELER_ROS_TEST_KEEP:-}" ] && echo "kept $work" || rm -rf "$work"
}
trap cleanup EXIT
fail() { echo "FAIL: $*"; for f in "$work"/*.log; do echo "--- $f"; tail -20 "$f"; done; exit 1; }

port=$(/usr/bin/python3 -c 'import socket; s=socket.socket(); s.bind(("127.0.0.1",0)); print(s.getsockname()[1])')
export ROS_MASTER_URI=http://127.0.0.1:$port ROS_IP=127.0.0.1 ROS_HOME=$work/ros_home
export ROS_LOG_DIR=$work/ros_log PYTHONUNBUFFERED=1
mkdir -p "$ROS_HOME"

"$cli" simulate "$src/data/scenarios/pool_wall.yaml" -o "$work/log" --bag "$work/log/log.bag" \
  --duration 24 > "$work/simulate.log" 2>&1 || fail "simulate"
# The window poses when reconstruct has them, else the motion capture's.
poses=window
"$cli" reconstruct "$work/log/log.bag" -o "$work/rec" --no-report --poses window \
  > "$work/reconstruct.log" 2>&1 || {
  poses=mocap
  "$cli" reconstruct "$work/log/log.bag" -o "$work/rec" --no-report --poses mocap \
    > "$work/reconstruct.log" 2>&1 || fail "reconstruct"
}
echo "reconstruct --poses $poses: $(($(wc -l < "$work/rec/contacts.csv") - 1)) contacts"

rosmaster --core -p "$port" > "$work/master.log" 2>&1 &
pids+=($!)
for i in $(seq 50); do rosparam list > /dev/null 2>&1 && break; sleep 0.1; done
rosparam set /use_sim_time true || fail "no rosmaster on port $port"

"$node" __name:=feeler_node _config:="$src/data/config/bluerov2_antenna.yaml" \
  _latency_csv:="$work/latency.csv" _map_dir:="$work/map" > "$work/node.log" 2>&1 &
node_pid=$!
pids+=($node_pid)
mkdir -p "$work/checker"
/usr/bin/python3 "$src/test/ros/checker.py" "$work/checker" > "$work/checker.log" 2>&1 &
checker_pid=$!
pids+=($checker_pid)
for i in $(seq 100); do [ -e "$work/checker/checker.ready" ] && break; sleep 0.1; done
sleep 1  # the subscriptions connect

# Phase A.
rosbag play -q --clock --hz 1000 --wait-for-subscribers "$work/log/log.bag" \
  > "$work/play_a.log" 2>&1 || fail "rosbag play (phase A)"
sleep 1.5
kill -USR1 $checker_pid
kill -0 $node_pid 2> /dev/null || fail "feeler_node died in phase A"

# Phase B: 10 s of the bag again; haptic frames from their own publisher.
rosbag play -q --clock --hz 1000 -u 10 "$work/log/log.bag" --topics /qualisys/bluerov2/pose \
  /bluerov2/imu /bluerov2/depth /motor_position > "$work/play_b.log" 2>&1 &
play_b=$!
pids+=($play_b)
rosbag play -q -u 3 "$work/log/log.bag" --topics /data_opencm > "$work/play_h1.log" 2>&1
sleep 2  # the haptic topic lost
rosbag play -q -s 5 -u 5 "$work/log/log.bag" --topics /data_opencm > "$work/play_h2.log" 2>&1
wait $play_b
sleep 1.5  # a last diagnostics message

/usr/bin/python3 "$src/test/ros/save_map.py" /feeler_node > "$work/save.log" 2>&1 || fail "save_map service"
[ -s "$work/map/map.pcd" ] && [ -s "$work/map/map.bt" ] || fail "save_map wrote no map.pcd/map.bt"
kill -INT $node_pid
for i in $(seq 50); do kill -0 $node_pid 2> /dev/null || break; sleep 0.1; done
kill -0 $node_pid 2> /dev/null && fail "feeler_node still running 5 s after SIGINT"
wait $node_pid
rc=$?
[ $rc -eq 0 ] || fail "feeler_node exited $rc after SIGINT"
echo "ok   feeler_node shut down cleanly on SIGINT (exit 0)"
kill -INT $checker_pid
wait $checker_pid
/usr/bin/python3 "$src/test/ros/compare.py" "$work/rec/contacts.csv" "$work/checker/contacts.csv" \
  "$work/checker/checker.json" "$work/latency.csv" || fail "comparison"
