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

#: Scenes: the world publisher writes ``occupancy`` and ``true_cost`` with a 50-deep
#: transient_local history, and the nodes that must see every scene (demonstrator,
#: learner, planner) read with a 50-deep queue: scenes that arrive while their callbacks
#: are busy are not overwritten, and one that starts (or restarts) late still gets the
#: last 50. A depth-1 reader (RViz, nav2) gets the latest, as from a latched map.
EVERY_SCENE = QoSProfile(depth=50, history=HistoryPolicy.KEEP_LAST,
                         reliability=ReliabilityPolicy.RELIABLE,
                         durability=DurabilityPolicy.TRANSIENT_LOCAL)

#: ``get_plan``: reliable, volatile, keep all. With rclpy's default (keep the last 10) a
#: burst of requests from several clients overwrote all but 14 of 200 before the planner
#: took them (test_load); with keep-last 1,000 a burst of 1,600 never got all its
#: answers. Keep-all holds them, the writers wait instead (bench/load.py). A client that
#: sends many at once needs it for its answers too: pass this profile to create_client.
SERVICE_QUEUE = QoSProfile(history=HistoryPolicy.KEEP_ALL,
                           reliability=ReliabilityPolicy.RELIABLE,
                           durability=DurabilityPolicy.VOLATILE)
