# Served as is by sketchfaced (--web web); web/build.sh vendors three.js into web/vendor/.
