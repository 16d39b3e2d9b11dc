"""JEM-RMS/SFA path tracking: rmc, vsc and mcc laws, det A switching, controller node."""
