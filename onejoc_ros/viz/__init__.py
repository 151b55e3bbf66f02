"""Markers of the cell for Foxglove / RViz (pure shapes; the node is nodes/viz_node.py) and bag renderings."""
