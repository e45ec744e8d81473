# Deployment files (systemd, Docker, nginx) arrive with the deployment issue.
