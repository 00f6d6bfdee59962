"""The QoS profiles of the suite's topics, in one place.

"Latest state" topics (cost models, schedules, timelines) are reliable and
transient_local, so that a node which starts later still receives what was published
(nav2 latches its maps the same way). Event streams (object arrivals and the errors the
scheduler answers them with) are reliable with a queue deep enough for what a PLC bridge
sends in a burst.
"""
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

# Every built model, for a subscriber that starts after the builds.
COST_MODELS = QoSProfile(reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL,
                         history=HistoryPolicy.KEEP_LAST, depth=100)

# Schedules and robot timelines: the latest one, also for a late subscriber.
LATEST = QoSProfile(reliability=ReliabilityPolicy.RELIABLE,
                    durability=DurabilityPolicy.TRANSIENT_LOCAL,
                    history=HistoryPolicy.KEEP_LAST, depth=1)

# Object arrivals: every message of a burst is kept until the scheduler has taken it.
ARRIVALS = QoSProfile(reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.VOLATILE,
                      history=HistoryPolicy.KEEP_ALL)

# Refused arrivals: one per bad ObjectArrival, so as deep as the burst a bridge may send
# (the scheduler takes 1000 at once without loss; test_cell_nodes.py).
ARRIVAL_ERRORS = QoSProfile(reliability=ReliabilityPolicy.RELIABLE,
                            durability=DurabilityPolicy.VOLATILE,
                            history=HistoryPolicy.KEEP_LAST, depth=1000)
