"""
The learner's training process: Deep-LEARCH in a process of its own.

Training in a thread of the node held the GIL between torch and numba calls, and the
node's callbacks got a few dozen demonstrations a second in. Here the node keeps only
the ROS side (it stores the serialized demonstrations it receives) and this process
decodes them, trains (:class:`~deep_learch_ros.learning.online.OnlineLearch`) and
answers with the network's weights, in the protocol of :mod:`.training_protocol`.

With a checkpoint path, the checkpoint is written after every iteration. The first
iteration resumes from the checkpoint file if it fits the network; one that does
not is moved aside to ``<checkpoint>.refused`` (kept, not overwritten).

It ignores SIGINT and SIGTERM (a Ctrl-C reaches the whole process group; the node
decides when it stops) and exits on its own when the node's end of the pipe closes,
or within half a second of the node's death (SIGKILL included), even in the middle
of an iteration: an orphan would train on for nothing.
"""

import os
import signal
import threading
import time

from .protocol import Answer, Save, Step, Stop, Stopped, Unknown
from ..threads import limit_threads, spare_cores


def decode_demonstration(data: bytes):
    """Return (points [n, 2] in metres, frame_id, None), or (None, '', 'unreadable')."""
    from nav_msgs.msg import Path
    from rclpy.serialization import deserialize_message
    from ..ros.conversions import path_points
    try:
        msg = deserialize_message(data, Path)
    except Exception:             # whatever the bytes: refused, counted
        return None, '', 'unreadable'
    return path_points(msg), msg.header.frame_id, None


def take_in(learning, request: Step) -> None:
    """Hand the new scenes and (decoded) demonstrations of ``request`` to ``learning``."""
    for scene in request.scenes:
        learning.add_scene(scene)
    for key, data in request.demos:
        points, frame_id, refused = decode_demonstration(data)
        learning.add_demo(key, points, frame_id, refused)
    for key in request.dropped:
        learning.drop_scene(key)


def exit_with_parent(poll_s: float = 0.5) -> threading.Thread:
    """Start a thread that ends this process once its parent is gone (re-parented)."""
    parent = os.getppid()

    def watch():
        while os.getppid() == parent:
            time.sleep(poll_s)
        os._exit(0)         # the checkpoint on disk is the last finished iteration's
    thread = threading.Thread(target=watch, name='exit_with_parent', daemon=True)
    thread.start()
    return thread


def trainer_main(conn, config_dict: dict, device: str, checkpoint: str, threads: int,
                 compile_projection: bool = False, ray_address: str = '') -> None:
    """Serve the protocol of :mod:`.training_protocol` on ``conn`` until Stop or EOF."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_IGN)
    exit_with_parent()
    import torch
    from ..learning.online import OnlineLearch, Trained
    from ..learning.trainer import TrainConfig
    # Not every core by default: the graph's other nodes need one, and OpenMP's threads
    # wait on each other when one of them has no core (an iteration then crawls).
    limit_threads(threads if threads > 0 else spare_cores())
    learning = OnlineLearch(TrainConfig.from_dict(config_dict), device, checkpoint,
                            compile_projection=compile_projection, ray_address=ray_address)
    while True:
        try:
            request = conn.recv()
        except (EOFError, OSError):
            return                       # the node is gone
        if isinstance(request, Step):
            if request.config is not None:
                learning.set_config(TrainConfig.from_dict(request.config))
            take_in(learning, request)
            result = learning.step(request.min_scenes)
            if isinstance(result, Trained) and checkpoint:
                # After every iteration: a kill loses at most the one in progress.
                learning.save(checkpoint)
            # The threads it computes with, as /diagnostics shows them: what it really got.
            answer = Answer(result, dict(learning.counts, train_threads=torch.get_num_threads()))
        elif isinstance(request, Save):
            answer = learning.save(request.path)
        elif isinstance(request, Stop):
            conn.send(Stopped())
            return
        else:
            answer = Unknown(type(request).__name__)
        try:
            conn.send(answer)
        except (BrokenPipeError, OSError):
            return
