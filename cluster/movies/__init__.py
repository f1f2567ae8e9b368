"""Movies: encode frames to .mp4 / .webm / .gif (imageio, extra ``[movies]``) and
interpolate keyframe animations (camera by rotation about the centre, a time
series' step beside it).

::

    keyframes.load_animation(A.json) -> Animation -> frames(view, style, fps) -> (View, Style)
                                                  -> steps(fps) -> the step of each frame
    writer.MovieWriter(path, fps)    -> .append(rgb8) ... -> file (format from the extension)
"""

from cluster.movies.keyframes import Animation, load_animation, slerp_view
from cluster.movies.writer import MOVIE_SUFFIXES, MovieWriter, check_movie_path, read_movie

__all__ = [
    "MOVIE_SUFFIXES",
    "Animation",
    "MovieWriter",
    "check_movie_path",
    "load_animation",
    "read_movie",
    "slerp_view",
]
