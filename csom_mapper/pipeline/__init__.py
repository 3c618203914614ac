"""The mapping pipeline shared by the live node, offline replay and the evaluation: messages
-> (msg_defs) observations -> the CSOM, in stamp order; the replay and simulate engines.

May import: the core, formats, bags, msg_defs and sim_bridge; never rclpy.
"""
