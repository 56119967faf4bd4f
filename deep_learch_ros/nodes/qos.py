"""QoS profiles of the graph's topics (see DESIGN: latched maps, deep demonstration queues)."""

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

#: Maps and cost maps: reliable, transient_local, depth 1 (like nav2's map_server), so a
#: late subscriber, itself transient_local, gets the latest.
LATCHED = QoSProfile(depth=1, history=HistoryPolicy.KEEP_LAST,
                     reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.TRANSIENT_LOCAL)

#: Demonstrations: reliable, volatile, a deep queue (10,000: a burst of that many is
#: delivered whole; beyond it the oldest unread ones are dropped by DDS).
DEMONSTRATIONS = QoSProfile(depth=10000, history=HistoryPolicy.KEEP_LAST,
                            reliability=ReliabilityPolicy.RELIABLE,
                            durability=DurabilityPolicy.VOLATILE)

#: For a node that must see every scene, not only the latest (demonstrator, learner): the
#: same durability, but a reader queue of 50, so scenes that arrive while its callbacks are
#: busy are not overwritten.
EVERY_SCENE = QoSProfile(depth=50, history=HistoryPolicy.KEEP_LAST,
                         reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)
