"""Wire contract of the JEM-RMS/SFA suite: topics, QoS, conversions, params, bag tools."""
