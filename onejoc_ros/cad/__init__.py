"""Parts from CAD drawings (DXF, SVG) and part reports; pure Python, no ROS."""
