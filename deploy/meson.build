# `meson install` puts the bundled characters and the web client where the
# systemd unit and the Dockerfile point sketchfaced (share/sketchface/).
share_dir = get_option('datadir') / 'sketchface'
install_subdir(meson.project_source_root() / 'characters', install_dir : share_dir,
               install_tag : 'runtime')
install_subdir(meson.project_source_root() / 'web', install_dir : share_dir,
               exclude_files : ['meson.build'], install_tag : 'runtime')
