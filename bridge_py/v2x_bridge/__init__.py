"""v2x-coop bridge: highway-env intersection simulation (``sim``) and its rclpy node (``node``)."""

__all__ = ["sim"]
