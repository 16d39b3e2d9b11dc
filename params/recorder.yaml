# jem_recorder: records to <output>/<name>_0.mcap + metadata.yaml (rosbag2 layout, storage mcap).
# Every parameter with its meaning: `jem_recorder --help`.
jem_recorder:
  ros__parameters:
    output: ""                 # bag folder; empty: bags/jem_<UTC date>_<time>
    overwrite: false
    topics: ["/jem/**", "/diagnostics", "/clock"]   # names or patterns (* one token, ** any)
    exclude_regex: ""
    contract_topics: true      # subscribe the wire-contract topics before their publishers appear
    discovery_period_s: 0.5    # [s]
    time_source: header        # header: sim time from the stamps; receive: wall clock
    stamp_topics: ["/clock", "/jem/**"]   # whose stamps are log times (diagnostics: node clocks)
    stamp_pairs: ["/jem/controller/status=/jem/effort_command"]   # n-th status at n-th effort stamp
    flush_period_s: 0.25       # [s] a SIGKILL loses at most this much
    chunk_size: 1048576        # [bytes]
    compression: zstd
    reorder_window_s: 0.5      # [s of log time] held back, then written in log-time order
    transforms: true           # /tf, /tf_static, /robot_description from joint_states
    tf_rate_hz: 100.0          # [Hz] of sim time; 0: every joint state
    urdf_path: ""              # file or package:// URI; empty: the default model
