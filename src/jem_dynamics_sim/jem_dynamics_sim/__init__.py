"""Simulated JEM-RMS/SFA plant: URDF, flexible-joint dynamics, plant node, HIL bridge."""
