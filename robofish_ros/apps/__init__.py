"""The commands behind ``robofish``: each module runs one command and prints its lines / JSON.

The top of the layer order (core -> envs -> control -> {learning, evaluation} -> apps -> cli):
an app may import any library layer; nothing below imports an app. ``robofish_ros.cli`` only
parses arguments and calls ``command(args)`` of the module here.

    swim            open-loop swim (``robofish swim``)
    bench           ``robofish bench sim`` and ``bench pendulum``;  bench_train: ``bench train``
    train           ``robofish train``: the trainer with the evaluation layer's validation
    evaluate        ``robofish evaluate``;  compare: ``robofish compare``;  report: ``robofish report``
    tune_pid        ``robofish tune-pid``
    convert_policy  ``robofish convert-policy``: a torch ``.pt`` policy -> safetensors
"""
