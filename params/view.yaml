# jem_view: Foxglove WebSocket server of the live view (the arm, joint states, status, mode).
# Every parameter with its meaning: `jem_view --help`.
jem_view:
  ros__parameters:
    address: "127.0.0.1"       # loopback only; 0.0.0.0 serves every interface
    port: 8765                 # 0: any free port (printed at start)
    rate_hz: 50.0              # [Hz] most forwarded per 1 kHz topic
    urdf_path: ""              # file or package:// URI; empty: the default model
