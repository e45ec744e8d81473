/* Content negotiation: pick the reply's media type from an Accept header. */
#ifndef SF_HTTP_NEGOTIATE_H
#define SF_HTTP_NEGOTIATE_H

/* Index of the offered type the Accept header prefers (the highest q, ties
 * going to the earlier offer), 0 when there is no header, -1 when nothing
 * offered is acceptable (406). Offers are full types ("model/obj"); ranges
 * like "model/" "*" and "*" "/" "*" in the header match them. */
int sf_http_negotiate(const char *accept, const char *const *offers, int n_offers);

/* The media type of a Content-Type value, without parameters, compared
 * case-insensitively with type. */
int sf_http_media_is(const char *content_type, const char *type);

#endif
