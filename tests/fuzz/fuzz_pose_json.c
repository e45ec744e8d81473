/* JSON pose requests (server/pose_json.c, shared by the CLI and the HTTP
 * API) and keyframe documents (keyframes_json.c) for the tiny character;
 * what parses is posed, so the pipeline sees whatever passes validation. */
#include <stdio.h>
#include <stdlib.h>

#include "fuzz_common.h"
#include "keyframes_json.h"
#include "pose_json.h"
#include "posing.h"
#include "registry.h"

FUZZ_INITIALIZE_WITH_SERVER

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
    const sf_entry *e = fuzz_server()->registry->entries[0];
    sf_pose_json pj;
    sf_error err = {0};
    if (sf_pose_json_parse((const char *)data, size, &e->model, &pj, &err) == SF_OK) {
        sf_pose_result res;
        sf_error perr = {0};
        if (sf_pose(&e->poser, &pj.req, &res, &perr) == SF_OK)
            sf_pose_result_free(&res);
        sf_pose_json_free(&pj);
    } else if (!err.message[0]) {
        fprintf(stderr, "fuzz_pose_json: a refusal without a message\n");
        abort();
    }
    sf_keyframes k;
    sf_error kerr = {0};
    if (sf_keyframes_json_parse((const char *)data, size, &e->model, -1, &k, &kerr) == SF_OK) {
        sf_anim_frames f;
        if (sf_animation_frames(k.times, k.n, k.tension, 24, &f, &kerr) == SF_OK)
            sf_anim_frames_free(&f);
        sf_keyframes_free(&k);
    }
    return 0;
}
