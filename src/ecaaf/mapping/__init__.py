"""What the UAV knows: explored map and radio map."""
