//! Writers for sequences of RGB frames: a PNG folder, an animated GIF, an mp4 through ffmpeg (being written).
