# jem_replay: plays a bag back onto its topics. Every parameter: `jem_replay --help`.
# Open-loop controller run against a recorded plant stream:
#   topics: ["/jem/joint_states", "/jem/motor_states", "/clock"]
jem_replay:
  ros__parameters:
    bag: ""                      # the BAG argument overrides it
    rate: 1.0
    topics: ["/**"]              # names or patterns (* one token, ** any)
    exclude_regex: ""
    start_offset_s: 0.0          # [s]
    loop: false
    publish_clock: true          # when the bag has no /clock of its own
    clock_frequency_hz: 100.0    # [Hz]
    check_bag: true              # verify all chunks before playing
    wait_for_subscribers_s: 0.0  # [s]
